/* fw_common.h: the frameworks' shared helpers (fw_common.c); fw_repr is declared in fmu_model.h. */
#ifndef FW_COMMON_H
#define FW_COMMON_H

#include <stddef.h>
#include <stdint.h>

/* FNV-1a 64 of n bytes: the checksum that ends a serialized FMU state. */
uint64_t fw_fnv1a64(const unsigned char *p, size_t n);

#endif /* FW_COMMON_H */
