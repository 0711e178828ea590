#include "v2.h"

#include "wire.h"

namespace amb {

using namespace cfg;

uint8_t parse_header(const uint8_t* data, size_t n, Header* h) {
  if (data == nullptr || n < kHeaderSize + kCrcSize) return kReasonShort;
  if (n > kMaxDatagram) return kReasonLong;
  if (get_u16(data + kOffHeaderMagic) != kMagic) return kReasonBadMagic;
  if (data[kOffHeaderVersion] != kVersion) return kReasonBadVersion;
  const uint32_t length = get_u16(data + kOffHeaderLength);
  const size_t total = size_t(kHeaderSize) + length + kCrcSize;
  if (n < total) return kReasonShort;
  if (n > total) return kReasonLong;
  if (get_u32(data + total - kCrcSize) != crc32(data, total - kCrcSize)) return kReasonBadCrc;
  h->type = data[kOffHeaderType];
  h->session = get_u32(data + kOffHeaderSession);
  h->seq = get_u32(data + kOffHeaderSeq);
  h->length = uint16_t(length);
  h->payload = data + kHeaderSize;
  return kOk;
}

uint8_t parse_claim(const Header& h, ClaimMsg* m) {
  if (h.length != kSizeClaim) return kReasonBadLength;
  const uint8_t flags = h.payload[kOffClaimFlags];
  if (flags & ~1u) return kReasonOutOfRange;  // reserved bits
  m->client_nonce = get_u32(h.payload + kOffClaimClientNonce);
  m->takeover = (flags & 1u) != 0;
  return kOk;
}

namespace {
// Half a raw unit of slack so that a limit encoded by round() is accepted.
constexpr float kAngleSlack = 0.5f * kScaleWindowPointAL;
constexpr float kDSlack = 0.5f * kScaleWindowPointD;

bool angle_ok(int16_t r) {
  if (r == INT16_MIN) return false;  // NaN sentinel
  const float a = raw_angle(r);
  return a >= kAMinRad - kAngleSlack && a <= kAMaxRad + kAngleSlack;
}
bool d_ok(uint16_t r) {
  if (r == UINT16_MAX) return false;  // NaN sentinel
  const float d = raw_d(r);
  return d >= kDMinM - kDSlack && d <= kDMaxM + kDSlack;
}
}  // namespace

uint8_t parse_window(const Header& h, WindowMsg* m) {
  // Same order as shared/protocol.py: fixed part, field ranges, exact length, points.
  if (h.length < kSizeWindow) return kReasonBadLength;
  const uint8_t* p = h.payload;
  const uint8_t count = p[kOffWindowCount];
  const uint32_t period = get_u32(p + kOffWindowPeriod);
  const uint8_t flags = p[kOffWindowFlags];
  if (period < kMinWindowPeriod || period > kMaxWindowPeriod) return kReasonOutOfRange;
  if (flags & ~1u) return kReasonOutOfRange;
  if (count < kMinWindowCount || count > kMaxWindowCount) return kReasonOutOfRange;
  if (h.length != kSizeWindow + uint32_t(count) * kSizeWindowPoint) return kReasonBadLength;
  m->start_us = get_u64(p + kOffWindowStart);
  m->period_us = period;
  m->relative = (flags & 1u) != 0;
  m->count = count;
  for (uint8_t i = 0; i < count; ++i) {
    const uint8_t* q = p + kSizeWindow + uint32_t(i) * kSizeWindowPoint;
    m->a_l[i] = get_i16(q + kOffWindowPointAL);
    m->a_r[i] = get_i16(q + kOffWindowPointAR);
    m->d[i] = get_u16(q + kOffWindowPointD);
    if (!angle_ok(m->a_l[i]) || !angle_ok(m->a_r[i]) || !d_ok(m->d[i])) return kReasonOutOfRange;
  }
  return kOk;
}

uint8_t parse_sync(const Header& h, uint8_t* pattern) {
  if (h.length != kSizeSync) return kReasonBadLength;
  if (h.payload[kOffSyncPattern] > kMaxSyncPattern) return kReasonOutOfRange;
  *pattern = h.payload[kOffSyncPattern];
  return kOk;
}

uint8_t parse_torque(const Header& h, bool* on) {
  if (h.length != kSizeTorque) return kReasonBadLength;
  if (h.payload[kOffTorqueOn] > kMaxTorqueOn) return kReasonOutOfRange;
  *on = h.payload[kOffTorqueOn] != 0;
  return kOk;
}

uint8_t parse_ping(const Header& h, uint64_t* host_time_us) {
  if (h.length != kSizePing) return kReasonBadLength;
  *host_time_us = get_u64(h.payload + kOffPingHostTime);
  return kOk;
}

uint8_t parse_release(const Header& h) {
  return h.length == kSizeRelease ? kOk : uint8_t(kReasonBadLength);
}

size_t encode_frame(uint8_t type, uint32_t session, uint32_t seq, const uint8_t* payload,
                    uint16_t length, uint8_t* out, size_t cap) {
  const size_t total = size_t(kHeaderSize) + length + kCrcSize;
  if (out == nullptr || cap < total) return 0;
  put_u16(out + kOffHeaderMagic, kMagic);
  out[kOffHeaderVersion] = kVersion;
  out[kOffHeaderType] = type;
  put_u32(out + kOffHeaderSession, session);
  put_u32(out + kOffHeaderSeq, seq);
  put_u16(out + kOffHeaderLength, length);
  for (uint16_t i = 0; i < length; ++i) out[kHeaderSize + i] = payload[i];
  put_u32(out + kHeaderSize + length, crc32(out, kHeaderSize + length));
  return total;
}

size_t encode_telemetry(const TelemetryMsg& m, uint32_t session, uint32_t seq, uint8_t* out,
                        size_t cap) {
  uint8_t p[kSizeTelemetry];
  put_u64(p + kOffTelemetryTRobot, m.t_robot_us);
  put_u32(p + kOffTelemetryLastWindowSeq, m.last_window_seq);
  put_u64(p + kOffTelemetryLastWindowRx, m.last_window_rx_us);
  put_i16(p + kOffTelemetryALMeasured, m.a_l_measured);
  put_i16(p + kOffTelemetryARMeasured, m.a_r_measured);
  put_u16(p + kOffTelemetryDMeasured, m.d_measured);
  put_i16(p + kOffTelemetryALCommanded, m.a_l_commanded);
  put_i16(p + kOffTelemetryARCommanded, m.a_r_commanded);
  put_u16(p + kOffTelemetryDCommanded, m.d_commanded);
  put_u16(p + kOffTelemetryBattery, m.battery_mv);
  put_u32(p + kOffTelemetryFlags, m.flags);
  put_u8(p + kOffTelemetryLed, m.led);
  put_u16(p + kOffTelemetrySyncCount, m.sync_count);
  put_u64(p + kOffTelemetrySyncStart, m.sync_start_us);
  put_u32(p + kOffTelemetryAccepted, m.accepted);
  for (uint32_t i = 0; i < kReasonCount; ++i) put_u16(p + kOffTelemetryRejected + 2 * i, m.rejected[i]);
  static_assert(kOffTelemetryRejected + 2 * kReasonCount == kSizeTelemetry, "telemetry layout");
  return encode_frame(kMsgTelemetry, session, seq, p, uint16_t(kSizeTelemetry), out, cap);
}

size_t encode_session(uint8_t result, uint32_t granted, uint32_t nonce, uint64_t t_us,
                      uint32_t session, uint32_t seq, uint8_t* out, size_t cap) {
  uint8_t p[kSizeSession];
  put_u8(p + kOffSessionResult, result);
  put_u32(p + kOffSessionGrantedSession, granted);
  put_u32(p + kOffSessionClientNonce, nonce);
  put_u64(p + kOffSessionTRobot, t_us);
  return encode_frame(kMsgSession, session, seq, p, uint16_t(kSizeSession), out, cap);
}

size_t encode_pong(uint64_t host_time_us, uint64_t t_rx_us, uint32_t session, uint32_t seq,
                   uint8_t* out, size_t cap) {
  uint8_t p[kSizePong];
  put_u64(p + kOffPongHostTime, host_time_us);
  put_u64(p + kOffPongTRobotRx, t_rx_us);
  return encode_frame(kMsgPong, session, seq, p, uint16_t(kSizePong), out, cap);
}

// Round half away from zero, saturating: the same rule as Python's round() except at
// exact .5 ties (never produced by scaled measurements in practice).
int16_t angle_raw(float a_rad) {
  if (!(a_rad == a_rad)) return INT16_MIN;
  float r = a_rad / kScaleWindowPointAL;
  r += (r >= 0.0f) ? 0.5f : -0.5f;
  if (r >= 32767.0f) return 32767;
  if (r <= -32767.0f) return -32767;
  return int16_t(r);
}

uint16_t d_raw(float d_m) {
  if (!(d_m == d_m)) return UINT16_MAX;
  float r = d_m / kScaleWindowPointD + 0.5f;
  if (r <= 0.0f) return 0;
  if (r >= 65534.0f) return 65534;
  return uint16_t(r);
}

}  // namespace amb
