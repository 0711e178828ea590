#include "core.h"

#include <new>

#include "wire.h"

namespace amb {

using namespace cfg;

// ------------------------------------------------------------------ calibration
namespace {
int32_t round_i(float x) { return int32_t(x >= 0.0f ? x + 0.5f : x - 0.5f); }
int32_t clamp_i(int32_t v, int32_t lo, int32_t hi) { return v < lo ? lo : (v > hi ? hi : v); }
float clamp_f(float v, float lo, float hi, bool* hit) {
  if (v < lo) {
    *hit = true;
    return lo;
  }
  if (v > hi) {
    *hit = true;
    return hi;
  }
  return v;
}
float step_toward(float from, float to, float max_step, bool* limited) {
  const float d = to - from;
  if (d > max_step) {
    *limited = true;
    return from + max_step;
  }
  if (d < -max_step) {
    *limited = true;
    return from - max_step;
  }
  return to;
}
float absf(float x) { return x < 0.0f ? -x : x; }
uint32_t mix32(uint32_t x) {  // murmur3 finaliser: spreads session ids
  x ^= x >> 16;
  x *= 0x85EBCA6Bu;
  x ^= x >> 13;
  x *= 0xC2B2AE35u;
  x ^= x >> 16;
  return x;
}
}  // namespace

int32_t left_counts(float a) {
  return clamp_i(round_i(float(kLeftZeroCounts) + float(kLeftDirection) * a * kLeftCountsPerRad),
                 kLeftMinCounts, kLeftMaxCounts);
}
int32_t right_counts(float a) {
  return clamp_i(
      round_i(float(kRightZeroCounts) + float(kRightDirection) * a * kRightCountsPerRad),
      kRightMinCounts, kRightMaxCounts);
}
int32_t actuator_command(float d) {
  return clamp_i(round_i((d - kActuatorDZeroM) / kActuatorStrokeM * float(kActuatorCommandMax)),
                 0, kActuatorCommandMax);
}
float left_rad(int32_t c) {
  return float(c - kLeftZeroCounts) / (float(kLeftDirection) * kLeftCountsPerRad);
}
float right_rad(int32_t c) {
  return float(c - kRightZeroCounts) / (float(kRightDirection) * kRightCountsPerRad);
}
float actuator_d(int32_t c) {
  return kActuatorDZeroM + float(c) / float(kActuatorCommandMax) * kActuatorStrokeM;
}

// ------------------------------------------------------------------ lifecycle
void Core::init(uint64_t t_us) {
  this->~Core();
  new (this) Core();  // reset in place: no multi-KB temporary on a small task stack
  now_ = t_us;
  // first tick on the control grid at or after t
  next_tick_ = ((t_us + kControlPeriodUs - 1) / kControlPeriodUs) * kControlPeriodUs;
  // Boot state: torque off. The actuator has no feedback: assume it sits retracted
  // (D_min) until commanded; the servos start from their first present position.
  target_ = Shape{kAMinRad, kAMinRad, kDMinM};
  cmd_ = target_;
}

void Core::advance_to(uint64_t t_us) {
  while (next_tick_ <= t_us) {
    now_ = next_tick_;
    tick();
    next_tick_ += kControlPeriodUs;
  }
  if (t_us > now_) now_ = t_us;
}

void Core::deliver(PortKind kind, const uint8_t* data, size_t n, uint64_t peer, uint64_t t_us) {
  advance_to(t_us);
  if (kind == kPortUdp) {
    handle_udp(data, n, peer);
    return;
  }
  if (kind != kPortLegacy || data == nullptr) return;
  for (size_t i = 0; i < n; ++i) {
    const uint32_t before = legacy_parser_.errors();
    LegacyFrame f;
    const bool done = legacy_parser_.push(data[i], &f);
    if (legacy_parser_.errors() != before) reject(kReasonLegacyMalformed);
    if (done) handle_legacy(f);
  }
}

void Core::set_measured(int32_t l, int32_t r, bool l_ok, bool r_ok, float battery_v) {
  meas_counts_[0] = l;
  meas_counts_[1] = r;
  meas_alive_[0] = l_ok;
  meas_alive_[1] = r_ok;
  meas_ever_ = true;
  meas_us_ = now_;
  battery_v_ = (battery_v == battery_v) ? battery_v : 0.0f;
}

void Core::reject(uint8_t reason) {
  if (reason < kReasonCount && rejected_[reason] != UINT16_MAX) ++rejected_[reason];
}

// ------------------------------------------------------------------ windows
void Core::clear_windows() {
  for (auto& w : win_) w.used = false;
}

Window* Core::new_window() {
  // A free slot, else the oldest (a newer window supersedes it once started anyway).
  Window* best = nullptr;
  for (auto& w : win_) {
    if (!w.used) return &w;
    if (best == nullptr || w.order < best->order) best = &w;
  }
  return best;
}

void Core::accept_window(const WindowMsg& m, uint32_t seq) {
  Window* w = new_window();
  w->used = true;
  w->order = ++order_;
  w->seq = seq;
  w->start_us = m.relative ? now_ + m.start_us : m.start_us;
  w->n = m.count;
  for (uint8_t i = 0; i < m.count; ++i) {
    w->off_us[i] = uint32_t(i) * m.period_us;
    w->pts[i] = Shape{raw_angle(m.a_l[i]), raw_angle(m.a_r[i]), raw_d(m.d[i])};
  }
}

// The newest started window plays; older ones are dropped so that a stale setpoint can
// never come back. After the failsafe deadline the setpoint is frozen at its value there.
void Core::play() {
  const uint64_t deadline = last_cmd_us_ + kFailsafeTimeoutUs;
  const uint64_t te = (have_command_ && now_ > deadline) ? deadline : now_;
  Window* cur = nullptr;
  for (auto& w : win_)
    if (w.used && w.start_us <= te && (cur == nullptr || w.order > cur->order)) cur = &w;
  if (cur == nullptr) return;  // nothing started yet: hold
  for (auto& w : win_)
    if (w.used && w.order < cur->order) w.used = false;
  source_seq_ = cur->seq;
  const uint64_t dt = te - cur->start_us;
  const uint8_t last = uint8_t(cur->n - 1);
  if (dt >= cur->off_us[last]) {
    target_ = cur->pts[last];
    starved_ = true;
    return;
  }
  starved_ = false;
  uint8_t k = 0;
  while (k + 1 < cur->n && cur->off_us[k + 1] <= dt) ++k;
  const Shape& a = cur->pts[k];
  const Shape& b = cur->pts[k + 1];
  const float span = float(cur->off_us[k + 1] - cur->off_us[k]);
  const float u = span > 0.0f ? float(dt - cur->off_us[k]) / span : 1.0f;
  target_ = Shape{a.a_l + u * (b.a_l - a.a_l), a.a_r + u * (b.a_r - a.a_r), a.d + u * (b.d - a.d)};
}

// ------------------------------------------------------------------ control tick (100 Hz)
void Core::tick() {
  ++tick_count_;
  // session lapse: an owner silent for session_timeout loses the session
  if (session_ && now_ - owner_last_us_ >= kSessionTimeoutUs) session_ = false;
  if (legacy_active_ && now_ - legacy_last_us_ >= kSessionTimeoutUs) legacy_active_ = false;

  const Shape meas = measured_shape();
  if (!torque_on_) {
    // Follow the servos by hand so that torque-on starts where the fins are.
    if (meas_alive_[0]) cmd_.a_l = meas.a_l;
    if (meas_alive_[1]) cmd_.a_r = meas.a_r;
    target_ = cmd_;
    starved_ = false;
  } else {
    if (have_command_ && now_ - last_cmd_us_ >= kFailsafeTimeoutUs && !failsafe_) {
      failsafe_ = true;  // the zero gait: hold the setpoint reached at the deadline
      play();
      clear_windows();
    }
    if (!failsafe_) play();
    clamped_ = false;
    target_.a_l = clamp_f(target_.a_l, kAMinRad, kAMaxRad, &clamped_);
    target_.a_r = clamp_f(target_.a_r, kAMinRad, kAMaxRad, &clamped_);
    target_.d = clamp_f(target_.d, kDMinM, kDMaxM, &clamped_);
    slew_limited_ = false;
    const float dt = float(kControlPeriodUs) * 1e-6f;
    const float da = kServoSpeedRadPerS * dt;
    const float dd = kActuatorSpeedMPerS * dt;
    cmd_.a_l = step_toward(cmd_.a_l, target_.a_l, da, &slew_limited_);
    cmd_.a_r = step_toward(cmd_.a_r, target_.a_r, da, &slew_limited_);
    cmd_.d = step_toward(cmd_.d, target_.d, dd, &slew_limited_);
  }

  // stuck servo: commanded and measured disagree for too long while driven
  const float m[2] = {meas.a_l, meas.a_r};
  const float c[2] = {cmd_.a_l, cmd_.a_r};
  for (int i = 0; i < 2; ++i) {
    const bool off = torque_on_ && meas_alive_[i] && absf(c[i] - m[i]) > kStuckErrorRad;
    if (!off) {
      stuck_since_[i] = now_;
      stuck_[i] = false;
    } else if (now_ - stuck_since_[i] >= kStuckTimeUs) {
      stuck_[i] = true;
    }
  }

  if (sync_pending_ && now_ - sync_start_us_ >= uint64_t(kLedSyncLen) * kLedSyncBitPeriodUs)
    sync_pending_ = false;

  if (tick_count_ % (kTelemetryPeriodUs / kControlPeriodUs) == 0 && session_) send_telemetry();
}

Shape Core::measured_shape() const {
  // Servo present positions; D is estimated from the slew-limited command, which moves
  // at the actuator's own speed limit (the L12 has no position feedback).
  Shape s = cmd_;
  if (meas_ever_) {
    if (meas_alive_[0]) s.a_l = left_rad(meas_counts_[0]);
    if (meas_alive_[1]) s.a_r = right_rad(meas_counts_[1]);
  }
  return s;
}

void Core::torque(bool on) {
  if (on && !torque_on_) {
    cmd_ = measured_shape();
    target_ = cmd_;
    clear_windows();
    have_command_ = false;  // no failsafe until the first command after torque on
    failsafe_ = false;
  }
  if (!on) {
    clear_windows();
    failsafe_ = false;
    have_command_ = false;
  }
  torque_on_ = on;
}

uint32_t Core::flags() const {
  uint32_t f = 0;
  if (torque_on_) f |= kFlagTorqueOn;
  if (failsafe_) f |= kFlagFailsafe;
  if (starved_ && !failsafe_) f |= kFlagStarved;
  if (session_) f |= kFlagSession;
  if (sync_pending_) f |= kFlagSyncActive;
  const bool stale = !meas_ever_ || now_ - meas_us_ > kServoTimeoutUs;
  if (stale || !meas_alive_[0]) f |= kFlagServoLeftLost;
  if (stale || !meas_alive_[1]) f |= kFlagServoRightLost;
  if (stuck_[0]) f |= kFlagServoLeftStuck;
  if (stuck_[1]) f |= kFlagServoRightStuck;
  if (slew_limited_) f |= kFlagSlewLimited;
  if (clamped_) f |= kFlagClamped;
  if (legacy_active_) f |= kFlagLegacy;
  if (fatal_ != kFatalNone) f |= kFlagFault;
  if (meas_ever_ && battery_v_ > 0.0f && battery_v_ < kBatteryLowV) f |= kFlagBatteryLow;
  return f;
}

Outputs Core::outputs() const {
  Outputs o;
  o.torque_on = torque_on_;
  o.left_goal_counts = left_counts(cmd_.a_l);
  o.right_goal_counts = right_counts(cmd_.a_r);
  o.actuator_command = actuator_command(cmd_.d);
  o.actuator_pulse_us =
      kActuatorPulseMinUs + (o.actuator_command * (kActuatorPulseMaxUs - kActuatorPulseMinUs) +
                             kActuatorCommandMax / 2) / kActuatorCommandMax;
  o.target = target_;
  o.commanded = cmd_;
  o.measured = measured_shape();
  o.flags = flags();
  o.source_seq = source_seq_;
  return o;
}

// ------------------------------------------------------------------ LED
uint8_t Core::led_code() const {
  const uint32_t f = flags();
  if (fatal_ == kFatalStackOverflow) return kLedStackOverflow;
  if (fatal_ == kFatalMallocFailed) return kLedMallocFailed;
  if (fatal_ == kFatalRtos) return kLedRtosFatal;
  if (f & (kFlagServoLeftLost | kFlagServoRightLost | kFlagServoLeftStuck | kFlagServoRightStuck))
    return kLedFault;
  if (failsafe_) return kLedFailsafe;
  if (session_ || legacy_active_) return kLedPilotConnected;
  if (ap_up_) return kLedApUp;
  return kLedBoot;
}

bool Core::led() const {
  if (sync_pending_ && now_ >= sync_start_us_) {
    const uint64_t i = (now_ - sync_start_us_) / kLedSyncBitPeriodUs;
    if (i < kLedSyncLen) return kLedSyncBits[i] != 0;
  }
  const uint8_t code = led_code();
  const uint64_t i = (now_ / kLedCodeBitPeriodUs) % kLedCodeLen[code];
  return kLedCodeBits[code][i] != 0;
}

// ------------------------------------------------------------------ outbox
void Core::send(uint8_t kind, uint64_t peer, const uint8_t* buf, size_t n) {
  if (n == 0 || n > kOutMax) return;
  if (out_count_ == kOutSlots) {  // drop the oldest: fresh telemetry matters more
    out_head_ = uint8_t((out_head_ + 1) % kOutSlots);
    --out_count_;
    ++out_dropped_;
  }
  Out& o = out_[(out_head_ + out_count_) % kOutSlots];
  o.kind = kind;
  o.peer = peer;
  o.len = uint8_t(n);
  for (size_t i = 0; i < n; ++i) o.data[i] = buf[i];
  ++out_count_;
}

size_t Core::pop_outgoing(uint8_t* kind, uint64_t* peer, uint8_t* buf, size_t cap) {
  if (out_count_ == 0) return 0;
  const Out& o = out_[out_head_];
  if (buf == nullptr || cap < o.len) return 0;
  for (size_t i = 0; i < o.len; ++i) buf[i] = o.data[i];
  if (kind) *kind = o.kind;
  if (peer) *peer = o.peer;
  const size_t n = o.len;
  out_head_ = uint8_t((out_head_ + 1) % kOutSlots);
  --out_count_;
  return n;
}

void Core::send_session(uint8_t result, uint32_t granted, uint32_t nonce, uint64_t peer) {
  uint8_t buf[kOutMax];
  const size_t n = encode_session(result, granted, nonce, now_, granted, ++tx_seq_, buf, sizeof buf);
  send(kPortUdp, peer, buf, n);
}

void Core::send_telemetry() {
  TelemetryMsg t;
  const Shape m = measured_shape();
  t.t_robot_us = now_;
  t.last_window_seq = last_window_seq_;
  t.last_window_rx_us = last_window_rx_us_;
  t.a_l_measured = angle_raw(m.a_l);
  t.a_r_measured = angle_raw(m.a_r);
  t.d_measured = d_raw(m.d);
  t.a_l_commanded = angle_raw(cmd_.a_l);
  t.a_r_commanded = angle_raw(cmd_.a_r);
  t.d_commanded = d_raw(cmd_.d);
  const float mv = battery_v_ * 1000.0f + 0.5f;
  t.battery_mv = mv <= 0.0f ? 0 : (mv >= 65535.0f ? 65535 : uint16_t(mv));
  t.flags = flags();
  t.led = led() ? 1 : 0;
  t.sync_count = sync_count_;
  t.sync_start_us = sync_start_us_;
  t.accepted = accepted_;
  for (uint32_t i = 0; i < kReasonCount; ++i) t.rejected[i] = rejected_[i];
  uint8_t buf[kOutMax];
  const size_t n = encode_telemetry(t, session_id_, ++tx_seq_, buf, sizeof buf);
  send(kPortUdp, owner_peer_, buf, n);
}

// ------------------------------------------------------------------ v2 (UDP)
bool Core::check_seq(uint32_t seq, uint32_t* last, bool* have) {
  if (*have && seq == *last) {
    reject(kReasonDuplicate);
    return false;
  }
  if (*have && seq < *last) {
    reject(kReasonStale);
    return false;
  }
  return true;
}

void Core::handle_udp(const uint8_t* data, size_t n, uint64_t peer) {
  Header h;
  uint8_t r = parse_header(data, n, &h);
  if (r != kOk) return reject(r);

  if (h.type == kMsgPing) {
    uint64_t host_t = 0;
    if ((r = parse_ping(h, &host_t)) != kOk) return reject(r);
    ++accepted_;
    uint8_t buf[kOutMax];
    const size_t len = encode_pong(host_t, now_, session_ ? session_id_ : 0, ++tx_seq_, buf, sizeof buf);
    return send(kPortUdp, peer, buf, len);
  }

  if (h.type == kMsgClaim) {
    ClaimMsg c;
    if ((r = parse_claim(h, &c)) != kOk) return reject(r);
    const bool same = session_ && c.client_nonce == session_nonce_;
    if (session_ && !same && !c.takeover) {
      reject(kReasonSessionBusy);
      return send_session(kSessionRefusedBusy, 0, c.client_nonce, peer);
    }
    ++accepted_;
    if (same) {  // a repeated claim (lost reply): same session, same state
      owner_peer_ = peer;
      owner_last_us_ = now_;
      return send_session(kSessionGranted, session_id_, c.client_nonce, peer);
    }
    if (session_) send_session(kSessionTakenOver, 0, session_nonce_, owner_peer_);
    session_ = true;
    ++session_counter_;
    session_id_ = mix32(c.client_nonce ^ mix32(session_counter_ ^ uint32_t(now_))) | 1u;
    session_nonce_ = c.client_nonce;
    owner_peer_ = peer;
    owner_last_us_ = now_;
    have_window_seq_ = have_ctrl_seq_ = false;
    last_window_seq_ = last_ctrl_seq_ = 0;
    clear_windows();  // the new pilot starts from a hold, never from the old pilot's plan
    legacy_active_ = false;
    return send_session(kSessionGranted, session_id_, c.client_nonce, peer);
  }

  const bool known = h.type == kMsgWindow || h.type == kMsgSync || h.type == kMsgTorque ||
                     h.type == kMsgRelease;
  if (!known) return reject(kReasonUnknownType);
  if (!session_ || h.session != session_id_) return reject(kReasonNotOwner);

  switch (h.type) {
    case kMsgWindow: {
      WindowMsg w;
      if ((r = parse_window(h, &w)) != kOk) return reject(r);
      if (!w.relative && w.start_us > now_ + kMaxStartAheadUs) return reject(kReasonOutOfRange);
      if (w.relative && w.start_us > kMaxStartAheadUs) return reject(kReasonOutOfRange);
      if (!check_seq(h.seq, &last_window_seq_, &have_window_seq_)) return;
      const uint64_t start = w.relative ? now_ + w.start_us : w.start_us;
      if (start + uint64_t(w.count - 1) * w.period_us < now_) return reject(kReasonExpired);
      if (!torque_on_) return reject(kReasonTorqueOff);
      owner_last_us_ = now_;
      owner_peer_ = peer;
      last_window_seq_ = h.seq;
      have_window_seq_ = true;
      last_window_rx_us_ = now_;
      accept_window(w, h.seq);
      last_cmd_us_ = now_;
      have_command_ = true;
      failsafe_ = false;
      ++accepted_;
      return;
    }
    case kMsgSync:
    case kMsgTorque: {
      uint8_t pattern = 0;
      bool on = false;
      r = h.type == kMsgSync ? parse_sync(h, &pattern) : parse_torque(h, &on);
      if (r != kOk) return reject(r);
      if (!check_seq(h.seq, &last_ctrl_seq_, &have_ctrl_seq_)) return;
      last_ctrl_seq_ = h.seq;
      have_ctrl_seq_ = true;
      owner_last_us_ = now_;
      owner_peer_ = peer;
      ++accepted_;
      if (h.type == kMsgTorque) return torque(on);
      sync_pending_ = true;
      sync_start_us_ = now_;
      ++sync_count_;
      return;
    }
    default: {  // release
      if ((r = parse_release(h)) != kOk) return reject(r);
      ++accepted_;
      send_session(kSessionReleased, 0, session_nonce_, peer);
      session_ = false;
      clear_windows();
      return;
    }
  }
}

// ------------------------------------------------------------------ legacy (TCP)
void Core::send_legacy(uint8_t type, const uint8_t* data, size_t len) {
  uint8_t buf[kOutMax];
  send(kPortLegacy, 0, buf, legacy_frame(type, data, len, buf, sizeof buf));
}

void Core::send_legacy_text(const char* text) {
  size_t n = 0;
  while (text[n] != '\0' && n < 64) ++n;
  send_legacy(kLegacyString, reinterpret_cast<const uint8_t*>(text), n);
}

bool Core::motion_source_busy_for_legacy() const { return session_; }

void Core::handle_legacy(const LegacyFrame& f) {
  uint8_t out[24];
  const uint8_t t = f.type;
  const bool no_data = f.len == 0;
  auto malformed = [&]() {
    reject(kReasonLegacyMalformed);
    send_legacy_text("rejected: malformed message");
  };
  auto refuse = [&](const char* why) {
    reject(kReasonLegacyRejected);
    send_legacy_text(why);
  };

  if (t == kLegacyString) {
    ++accepted_;
    return send_legacy_text(kLegacyHello);
  }
  if (t == kLegacyActPosLim) {
    if (!no_data) return malformed();
    const uint32_t lim[6] = {uint32_t(kLeftMinCounts),  uint32_t(kLeftMaxCounts),
                             uint32_t(kRightMinCounts), uint32_t(kRightMaxCounts),
                             0u,                        uint32_t(kActuatorCommandMax)};
    for (int i = 0; i < 6; ++i) put_u32(out + 4 * i, lim[i]);
    ++accepted_;
    return send_legacy(t, out, 24);
  }
  if (t == kLegacyLDxlCurPos || t == kLegacyRDxlCurPos || t == kLegacyLinActCurPos) {
    if (!no_data) return malformed();
    const Shape m = measured_shape();
    int32_t v = t == kLegacyLDxlCurPos   ? (meas_ever_ ? meas_counts_[0] : left_counts(m.a_l))
                : t == kLegacyRDxlCurPos ? (meas_ever_ ? meas_counts_[1] : right_counts(m.a_r))
                                         : actuator_command(m.d);
    put_u32(out, uint32_t(v < 0 ? 0 : v));
    ++accepted_;
    return send_legacy(t, out, 4);
  }
  if (t == kLegacyTorqueOn || t == kLegacyTorqueOff) {
    if (!no_data) return malformed();
    if (motion_source_busy_for_legacy()) return refuse("rejected: a v2 pilot holds the session");
    ++accepted_;
    legacy_active_ = true;
    legacy_last_us_ = now_;
    torque(t == kLegacyTorqueOn);
    return send_legacy_text(t == kLegacyTorqueOn ? "torque on" : "torque off");
  }
  if (t == kLegacyActGoalTraj || t == kLegacyLDxlGoalPos || t == kLegacyRDxlGoalPos ||
      t == kLegacyLinActGoalPos) {
    const bool traj = t == kLegacyActGoalTraj;
    const uint8_t rows = uint8_t(f.len / 16);
    if (traj ? (f.len % 16 != 0 || rows == 0 || rows > kLegacyMaxRows) : f.len != 4)
      return malformed();
    if (motion_source_busy_for_legacy()) return refuse("rejected: a v2 pilot holds the session");
    if (!torque_on_) return refuse("rejected: torque is off");
    // Validate everything first, then build the window in place (no big stack copy).
    const uint8_t n = traj ? rows : 1;
    const uint8_t* p = f.data;
    const uint32_t v = traj ? 0u : get_u32(p);
    for (uint8_t i = 0; traj && i < rows; ++i) {
      const uint32_t tm = get_u32(p + 4 * i);
      const uint32_t l = get_u32(p + 4 * (rows + i));
      const uint32_t r = get_u32(p + 4 * (2 * rows + i));
      const uint32_t a = get_u32(p + 4 * (3 * rows + i));
      const bool ok = tm <= 60000u && (i == 0 || tm >= get_u32(p + 4 * (i - 1))) &&
                      l >= uint32_t(kLeftMinCounts) && l <= uint32_t(kLeftMaxCounts) &&
                      r >= uint32_t(kRightMinCounts) && r <= uint32_t(kRightMaxCounts) &&
                      a <= uint32_t(kActuatorCommandMax);
      if (!ok) return refuse("rejected: trajectory exceeds the actuation limits");
    }
    if (!traj) {
      const bool ok = t == kLegacyLDxlGoalPos
                          ? v >= uint32_t(kLeftMinCounts) && v <= uint32_t(kLeftMaxCounts)
                      : t == kLegacyRDxlGoalPos
                          ? v >= uint32_t(kRightMinCounts) && v <= uint32_t(kRightMaxCounts)
                          : v <= uint32_t(kActuatorCommandMax);
      if (!ok) return refuse("rejected: goal exceeds the actuation limits");
    }
    // Trajectories queue behind the one still playing (the lab host sends the next one
    // while the current plays); single goals start now.
    const uint64_t begin = (traj && legacy_end_us_ > now_) ? legacy_end_us_ : now_;
    const uint32_t first = traj ? get_u32(p) * 1000u : 0u;
    const Shape hold = target_;
    Window* dst = new_window();
    dst->used = true;
    dst->order = ++order_;
    dst->seq = ++legacy_counter_;
    dst->n = n;
    dst->start_us = begin + first;
    for (uint8_t i = 0; i < n; ++i) {
      if (traj) {
        dst->off_us[i] = get_u32(p + 4 * i) * 1000u - first;
        dst->pts[i] = Shape{left_rad(int32_t(get_u32(p + 4 * (rows + i)))),
                            right_rad(int32_t(get_u32(p + 4 * (2 * rows + i)))),
                            actuator_d(int32_t(get_u32(p + 4 * (3 * rows + i))))};
      } else {
        Shape s = hold;
        if (t == kLegacyLDxlGoalPos) s.a_l = left_rad(int32_t(v));
        if (t == kLegacyRDxlGoalPos) s.a_r = right_rad(int32_t(v));
        if (t == kLegacyLinActGoalPos) s.d = actuator_d(int32_t(v));
        dst->off_us[i] = 0;
        dst->pts[i] = s;
      }
    }
    const uint64_t end = dst->start_us + dst->off_us[n - 1];
    if (traj) legacy_end_us_ = end;
    legacy_active_ = true;
    legacy_last_us_ = now_;
    last_cmd_us_ = now_;
    have_command_ = true;
    failsafe_ = false;
    ++accepted_;
    if (!traj) return;
    put_u32(out, uint32_t(begin / 1000u));
    put_u32(out + 4, uint32_t(end / 1000u));
    return send_legacy(t, out, 8);
  }
  malformed();  // unknown type
}

}  // namespace amb
