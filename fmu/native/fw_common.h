/*
 * fw_common.h: the core that both FMI frameworks share (fw_common.c).  fmu_framework.c (FMI 2.0) and
 * fmu_framework3.c (FMI 3.0) are thin API layers: each fmiX function converts its FMI version's
 * types and calls the core, which owns the instance, the state machine, logging, the checks of
 * values being set, the tuning of parameters and FMU states.  What differs between the versions
 * (the logger callback, memory, the words of a few messages) the framework says once, in its
 * fw_version.  The services for the model (fw_log, fw_repr, ...) are declared in fmu_model.h.
 */
#ifndef FW_COMMON_H
#define FW_COMMON_H

#include <stddef.h>
#include <stdint.h>

#include "fmu_model.h"

/* FNV-1a 64 of n bytes: the checksum that ends a serialized FMU state. */
uint64_t fw_fnv1a64(const unsigned char *p, size_t n);

/* The local path of resource `file` in the folder `location` (is_uri: an FMI 2.0 file URI, percent-
 * decoded; else an FMI 3.0 path) into buf[n]; NULL if there is none (no location, not a local file
 * URI, too long).  The backend of fw_resource_path (fmu_model.h). */
const char *fw_join_resource(const char *location, int is_uri, const char *file, char *buf, size_t n);

/* ---- FMU states: one byte format for both frameworks ----
 * An FMU state is the serialized byte image itself (get/set and serialize/deserialize share it):
 *     0  char[8]   magic (fw_state_format.magic, NUL-terminated): which framework wrote it
 *     8  uint32    format version (fw_state_format.version: the model's state layout)
 *    12  uint32    byte-order mark 0x01020304 (the bytes are native-endian)
 *    16  uint64    total size in bytes
 *    24  char[40]  the FMU's GUID (FMI 2.0) or instantiationToken (FMI 3.0), NUL-padded
 *    64  int32     instance mode (fw_mode), int32 0
 *    72  ...       the model's state (model_state_size bytes)
 *   end  uint64    FNV-1a 64 checksum of every byte before it */
#define FW_STATE_HEADER_SIZE 72u

typedef struct {
    const char *magic;   /* 7 characters */
    uint32_t version;    /* bump when the model's state layout changes */
    const char *id_name; /* "GUID" or "token": how messages name the FMU's identity */
    const char *id;      /* this FMU's GUID / instantiationToken */
    const char *what;    /* "a StewartPlatform FMU state": what a bad magic is not */
} fw_state_format;

/* Bytes of a serialized state around a model state of state_size bytes. */
size_t fw_state_bytes(size_t state_size);

/* Write the state image (fw_state_bytes(state_size) bytes) of `state` in instance mode `mode`. */
void fw_state_write(const fw_state_format *f, int mode, const void *state, size_t state_size, unsigned char *buf);

/* Check size bytes at buf against format f: magic, version, byte order, size, identity, checksum and
 * a mode below n_modes.  Usable: 0, *mode and the model's bytes copied into `scratch` (which the model
 * then checks; nothing else is touched).  Else 1 and the reason in why[why_len]. */
int fw_state_read(const fw_state_format *f, const unsigned char *buf, size_t size, int n_modes, void *scratch,
                  size_t state_size, int *mode, char *why, size_t why_len);

/* ---- the core: instance, state machine, logging ---- */

#define FW_NAME_LEN 128
#define FW_MESSAGE_LEN 2048
#define FW_RESOURCE_LEN 4096

/* Log categories (declared in modelDescription.xml in this order, both FMI versions). */
enum { FW_CAT_ERROR = 0, FW_CAT_DISCARD, FW_CAT_WARNING, FW_CAT_FATAL, FW_CAT_EVENTS, FW_CAT_CALLS, FW_N_CATEGORIES };

/* Sets of instance modes (fw_mode), for the mode check at the start of every call. */
#define FW_M(x) (1u << (x))
#define FW_ANY_MODE (FW_M(FW_INSTANTIATED) | FW_M(FW_INITIALIZATION) | FW_M(FW_STEPPING) | FW_M(FW_TERMINATED) | \
                     FW_M(FW_INVALID))
#define FW_AFTER_INIT_START (FW_M(FW_INITIALIZATION) | FW_M(FW_STEPPING) | FW_M(FW_TERMINATED) | FW_M(FW_INVALID))
#define FW_SET_MODES (FW_M(FW_INSTANTIATED) | FW_M(FW_INITIALIZATION) | FW_M(FW_STEPPING))

/* What one FMI version's framework tells the core: one constant per framework. */
typedef struct {
    const char *prefix;                /* "fmi2": the prefix of its functions (fw_prefix) */
    uint32_t magic;                    /* fw_instance.magic while an instance of this framework lives */
    const char *const *mode_names;     /* FW_N_MODES names of the instance modes, as its messages say them */
    int resource_is_uri;               /* the resource location is a file URI (FMI 2.0), else a path */
    const char *exit_initialization;   /* what a doStep before initialization ends is told to call */
    const char *in_stepping;           /* "after initialization": when a fixed parameter cannot change */
    const char *state_arg;             /* "FMUstate": the FMU-state argument's name in messages */
    const fw_state_format *state_format;
    /* hand a message (already filtered by category and logging) to the host's logger */
    void (*emit)(const fw_instance *fw, fw_status status, const char *category, const char *text);
    void *(*alloc)(const fw_instance *fw, size_t n); /* n zeroed bytes for an FMU state, or NULL */
    void (*release)(const fw_instance *fw, void *p); /* free alloc's memory, and the instance's */
} fw_version;

/* The core's part of an instance.  A framework's instance starts with it (its own fields, e.g. the
 * host's callbacks, follow), so a framework casts between the two. */
struct fw_instance {
    uint32_t magic; /* version->magic while alive: catches some foreign pointers */
    const fw_version *version;
    char name[FW_NAME_LEN];
    int has_logger; /* the host gave a logger callback */
    int logging_on;
    unsigned char category_on[FW_N_CATEGORIES];
    fw_mode mode;
    void *state, *work;                 /* the model's memory */
    void *scratch_state, *scratch_work; /* candidate state while an FMU state or a tuning is validated */
    char resources[FW_RESOURCE_LEN];    /* the resource location as given ("" if none or too long) */
};

/* Bytes to allocate for an instance whose framework part is head_size bytes (>= sizeof(fw_instance)):
 * it and, behind it, the model's state and work memory, twice (live and scratch). */
size_t fw_instance_bytes(size_t head_size);

/* Set up the instance in mem (fw_instance_bytes(head_size) bytes, zeroed here): name, resource
 * location (kept for a model that reads a resource, fw_resource_path; any, or NULL, is fine
 * otherwise), logging, every category on, mode instantiated, the model's start values. */
void fw_instance_init(fw_instance *fw, size_t head_size, const fw_version *version, const char *name,
                      const char *resources, int has_logger, int logging_on);

/* FreeInstance: an instance of this framework (else nothing happens) is marked dead and freed. */
void fw_instance_free(const fw_version *version, void *instance);

/* Start of every entry point: NULL/foreign instance check, call log, mode check (an illegal call
 * logs an error naming the call and the mode).  The instance, or NULL for fmiXError. */
fw_instance *fw_enter(const fw_version *version, void *instance, const char *call, unsigned allowed);

/* fmiXDoStep's start: as fw_enter, but a step outside stepping mode is rejected with a message that
 * names the communication point and step size.  The instance, or NULL for fmiXError. */
fw_instance *fw_enter_step(const fw_version *version, void *instance, const char *call, double t, double h);

void fw_set_mode(fw_instance *fw, fw_mode mode);

/* "%s: %s" (call, why) as an error: for a function this FMU does not provide. */
fw_status fw_refuse(fw_instance *fw, const char *call, const char *why);

/* ---- the calls (after fw_enter; the framework returns the status as its FMI version's) ---- */

fw_status fw_set_debug_logging(fw_instance *fw, const char *call, int logging_on, size_t n_categories,
                               const char *const categories[]);
/* The start time (SetupExperiment, FMI 3.0's EnterInitializationMode) must be finite. */
fw_status fw_setup(fw_instance *fw, const char *call, double start_time);
fw_status fw_exit_initialization(fw_instance *fw);
fw_status fw_reset(fw_instance *fw);

/* A get, after its value references are checked: if any is an output, the outputs made current
 * (model_refresh); an error when there is no model to evaluate (invalid parameters). */
fw_status fw_refresh_outputs(fw_instance *fw, const char *call, int any_output);

/* May variable vr (a scalar value reference; `name` as the host names it) be set to `value` now?
 * 0 and an error logged if not (an output, or a fixed parameter while stepping); else 1, and
 * *any_parameter set when it is a tunable parameter set while stepping. */
int fw_settable(fw_instance *fw, const char *call, fw_vr vr, const char *name, double value, int *any_parameter);

/* Store checked values (store(state, work, values) calls model_set for each).  With a tunable
 * parameter set while stepping (any_parameter): into a copy that the model validates whole
 * (model_tune); only a valid set replaces the live state, so a rejected value changes nothing. */
fw_status fw_store(fw_instance *fw, int any_parameter, void (*store)(void *state, void *work, const void *values),
                   const void *values);

/* FMU states in the format version->state_format: Get (into *state, a new one if NULL), Set,
 * Free, SerializedSize, Serialize into out[size], Deserialize in[size] into *state.  A state that
 * fails any check (the format's, then the model's) is rejected whole; the instance is unchanged. */
fw_status fw_get_state(fw_instance *fw, const char *call, void **state);
fw_status fw_set_state(fw_instance *fw, const char *call, const void *state);
fw_status fw_free_state(fw_instance *fw, void **state);
fw_status fw_state_size(fw_instance *fw, const char *call, const void *state, size_t *size);
fw_status fw_serialize_state(fw_instance *fw, const char *call, const void *state, unsigned char *out, size_t size);
fw_status fw_deserialize_state(fw_instance *fw, const char *call, const unsigned char *in, size_t size, void **state);

#endif /* FW_COMMON_H */
