// Legacy TCP protocol (shared/LEGACY-PROTOCOL.md), byte-compatible with the lab's MATLAB
// AmoebotProtocol class:  FF FD CF | type | len | data (len - 2 bytes) | 0D 0A EF CD.
// LegacyParser is a byte-at-a-time state machine over the TCP stream (no buffer shifts,
// fixed 253-byte data buffer); framing errors are counted and the parser resynchronises
// on the next header.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "amoebot_config.h"

namespace amb {

constexpr size_t kLegacyMaxData = 253;  // the length byte counts data + 2

struct LegacyFrame {
  uint8_t type;
  uint8_t len;  // data bytes
  const uint8_t* data;
};

class LegacyParser {
 public:
  // Feed one byte. Returns true when a complete frame is ready in *out (valid until the
  // next call). A framing error increments errors() and restarts the header search.
  bool push(uint8_t byte, LegacyFrame* out);
  uint32_t errors() const { return errors_; }
  void reset() { state_ = 0; }

 private:
  uint8_t state_ = 0;  // 0..2 header bytes matched, 3 type, 4 len, 5 data, 6 tail
  uint8_t type_ = 0;
  uint8_t len_ = 0;
  uint16_t got_ = 0;
  uint32_t errors_ = 0;
  uint8_t data_[kLegacyMaxData];
};

// Build one robot -> host frame; returns its size or 0 when cap is too small.
size_t legacy_frame(uint8_t type, const uint8_t* data, size_t len, uint8_t* out, size_t cap);

}  // namespace amb
