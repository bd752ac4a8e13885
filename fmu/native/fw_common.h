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

#endif /* FW_COMMON_H */
