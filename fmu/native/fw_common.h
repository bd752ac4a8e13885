/* fw_common.h: the frameworks' shared helpers (fw_common.c); fw_repr is declared in fmu_model.h. */
#ifndef FW_COMMON_H
#define FW_COMMON_H

#include <stddef.h>
#include <stdint.h>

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

#endif /* FW_COMMON_H */
