// Protocol v2 codec (UDP). Layout, ids, scales and ranges come from the generated
// amoebot_config.h (shared/protocol.toml); the shared vectors in shared/vectors/ hold this
// codec and shared/protocol.py to the same bytes. Raw wire units: angles 1e-4 rad,
// D 1e-5 m, times us, battery mV. No heap, no exceptions; every parse returns kOk or a
// cfg::Reason.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "amoebot_config.h"

namespace amb {

constexpr uint8_t kOk = 0xFF;

struct Header {
  uint8_t type;
  uint32_t session;
  uint32_t seq;
  uint16_t length;         // payload bytes
  const uint8_t* payload;  // points into the datagram
};

// Framing: size, magic, version, declared length, CRC.
uint8_t parse_header(const uint8_t* data, size_t n, Header* h);

struct ClaimMsg {
  uint32_t client_nonce;
  bool takeover;
};
uint8_t parse_claim(const Header& h, ClaimMsg* m);

struct WindowMsg {
  uint64_t start_us;
  uint32_t period_us;
  bool relative;
  uint8_t count;
  int16_t a_l[cfg::kMaxWindowCount];  // raw 1e-4 rad
  int16_t a_r[cfg::kMaxWindowCount];
  uint16_t d[cfg::kMaxWindowCount];  // raw 1e-5 m
};
// Checks length, count, period, reserved flag bits and every point against the shape
// limits of the robot description (a trajectory that leaves them is out_of_range).
uint8_t parse_window(const Header& h, WindowMsg* m);
uint8_t parse_sync(const Header& h, uint8_t* pattern);
uint8_t parse_torque(const Header& h, bool* on);
uint8_t parse_ping(const Header& h, uint64_t* host_time_us);
uint8_t parse_release(const Header& h);

struct TelemetryMsg {
  uint64_t t_robot_us;
  uint32_t last_window_seq;
  uint64_t last_window_rx_us;
  int16_t a_l_measured, a_r_measured;
  uint16_t d_measured;
  int16_t a_l_commanded, a_r_commanded;
  uint16_t d_commanded;
  uint16_t battery_mv;
  uint32_t flags;
  uint8_t led;
  uint16_t sync_count;
  uint64_t sync_start_us;
  uint32_t accepted;
  uint16_t rejected[cfg::kReasonCount];
};

// Encoders write header + payload + CRC into out; they return the datagram size, or 0
// when cap is too small.
size_t encode_frame(uint8_t type, uint32_t session, uint32_t seq, const uint8_t* payload,
                    uint16_t length, uint8_t* out, size_t cap);
size_t encode_telemetry(const TelemetryMsg& m, uint32_t session, uint32_t seq, uint8_t* out,
                        size_t cap);
size_t encode_session(uint8_t result, uint32_t granted, uint32_t nonce, uint64_t t_us,
                      uint32_t session, uint32_t seq, uint8_t* out, size_t cap);
size_t encode_pong(uint64_t host_time_us, uint64_t t_rx_us, uint32_t session, uint32_t seq,
                   uint8_t* out, size_t cap);

// Raw <-> SI conversions (scales from the table).
inline float raw_angle(int16_t r) { return float(r) * cfg::kScaleWindowPointAL; }
inline float raw_d(uint16_t r) { return float(r) * cfg::kScaleWindowPointD; }
int16_t angle_raw(float a_rad);
uint16_t d_raw(float d_m);

}  // namespace amb
