// Little-endian byte access and CRC-32 for the wire codecs. Portable C++17: no heap,
// no exceptions, no OS calls. Units: none (bytes).
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace amb {

inline uint16_t get_u16(const uint8_t* p) { return uint16_t(p[0] | (p[1] << 8)); }
inline int16_t get_i16(const uint8_t* p) { return int16_t(get_u16(p)); }
inline uint32_t get_u32(const uint8_t* p) {
  return uint32_t(p[0]) | (uint32_t(p[1]) << 8) | (uint32_t(p[2]) << 16) | (uint32_t(p[3]) << 24);
}
inline uint64_t get_u64(const uint8_t* p) {
  return uint64_t(get_u32(p)) | (uint64_t(get_u32(p + 4)) << 32);
}
inline void put_u8(uint8_t* p, uint8_t v) { p[0] = v; }
inline void put_u16(uint8_t* p, uint16_t v) {
  p[0] = uint8_t(v);
  p[1] = uint8_t(v >> 8);
}
inline void put_i16(uint8_t* p, int16_t v) { put_u16(p, uint16_t(v)); }
inline void put_u32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = uint8_t(v >> (8 * i));
}
inline void put_u64(uint8_t* p, uint64_t v) {
  put_u32(p, uint32_t(v));
  put_u32(p + 4, uint32_t(v >> 32));
}

// CRC-32/IEEE (reflected 0xEDB88320, init and xorout 0xFFFFFFFF) = zlib.crc32.
// A 16-entry nibble table: 64 bytes of flash instead of 1 KB, fast enough for 10 Hz.
uint32_t crc32(const uint8_t* data, size_t n);

}  // namespace amb
