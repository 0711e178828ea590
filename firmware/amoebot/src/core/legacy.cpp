#include "legacy.h"

namespace amb {

using namespace cfg;

bool LegacyParser::push(uint8_t b, LegacyFrame* out) {
  switch (state_) {
    case 0:
    case 1:
    case 2:
      if (b == kLegacyHeader[state_]) {
        ++state_;
      } else {
        if (state_ != 0) ++errors_;
        state_ = (b == kLegacyHeader[0]) ? 1 : 0;
      }
      return false;
    case 3:
      type_ = b;
      state_ = 4;
      return false;
    case 4:
      if (b < 2) {  // the length counts data + 2
        ++errors_;
        state_ = 0;
        return false;
      }
      len_ = uint8_t(b - 2);
      got_ = 0;
      state_ = (len_ == 0) ? 6 : 5;
      return false;
    case 5:
      data_[got_++] = b;
      if (got_ == len_) {
        state_ = 6;
        got_ = 0;
      }
      return false;
    default:  // tail
      if (b != kLegacyTail[got_]) {
        ++errors_;
        state_ = (b == kLegacyHeader[0]) ? 1 : 0;
        return false;
      }
      if (++got_ < 4) return false;
      state_ = 0;
      out->type = type_;
      out->len = len_;
      out->data = data_;
      return true;
  }
}

size_t legacy_frame(uint8_t type, const uint8_t* data, size_t len, uint8_t* out, size_t cap) {
  const size_t total = 3 + 2 + len + 4;
  if (len > kLegacyMaxData || out == nullptr || cap < total) return 0;
  for (int i = 0; i < 3; ++i) out[i] = kLegacyHeader[i];
  out[3] = type;
  out[4] = uint8_t(len + 2);
  for (size_t i = 0; i < len; ++i) out[5 + i] = data[i];
  for (int i = 0; i < 4; ++i) out[5 + len + i] = kLegacyTail[i];
  return total;
}

}  // namespace amb
