// The AmoeBot firmware core: everything the robot decides, with no hardware, heap,
// exceptions, RTTI or OS calls. Time is passed in (microseconds since boot, robot clock);
// the HAL (firmware/amoebot/src/hal) or the host binding (c_api.h) drives it.
//
//   deliver(kind, bytes, n, peer, t_us)  a received UDP datagram (kPortUdp) or a chunk of
//                                        the legacy TCP stream (kPortLegacy); advances to t
//   advance_to(t_us)                     runs the 100 Hz control ticks up to t: window
//                                        playout with linear interpolation, limits, slew,
//                                        failsafe hold, session lapse, 10 Hz telemetry
//   set_measured(...)                    servo present positions, alive flags, battery
//   outputs()                            servo goal counts, actuator command and pulse
//   pop_outgoing(...)                    packets to send (telemetry, replies)
//   led()                                deck LED state (status codes or the sync pattern)
//
// Shapes are (a_L rad, a_R rad, D m); limits and calibration come from amoebot_config.h,
// generated from shared/robot.toml.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "amoebot_config.h"
#include "legacy.h"
#include "v2.h"

namespace amb {

enum PortKind : uint8_t { kPortUdp = 0, kPortLegacy = 1 };
// Fatal faults (FreeRTOS hooks); on the board the library blinks them itself.
enum FatalFault : uint8_t {
  kFatalNone = 0,
  kFatalStackOverflow = 1,
  kFatalMallocFailed = 2,
  kFatalRtos = 3
};

struct Shape {
  float a_l, a_r, d;
};

struct Outputs {
  bool torque_on;
  int32_t left_goal_counts, right_goal_counts;
  int32_t actuator_command;  // 0..command_max
  int32_t actuator_pulse_us;
  Shape target;     // playout setpoint after limits (what the window asks for now)
  Shape commanded;  // after slew (what the actuators are told)
  Shape measured;   // servo present positions; D is the estimate (no feedback)
  uint32_t flags;   // cfg::kFlag*
  uint32_t source_seq;  // seq of the window being played (0: none)
};

constexpr uint8_t kOutSlots = 6;
constexpr size_t kOutMax = 112;  // largest packet: telemetry 103 bytes
constexpr uint8_t kWindowSlots = 4;
constexpr uint8_t kMaxPoints = cfg::kMaxWindowCount;

struct Window {
  bool used;
  uint32_t order;   // acceptance order (newest wins once started)
  uint32_t seq;     // wire seq (v2) or legacy counter, reported as source_seq
  uint64_t start_us;  // robot time of point 0
  uint8_t n;
  uint32_t off_us[kMaxPoints];  // time of point i after start (off_us[0] = 0)
  Shape pts[kMaxPoints];
};

class Core {
 public:
  void init(uint64_t t_us);
  void deliver(PortKind kind, const uint8_t* data, size_t n, uint64_t peer, uint64_t t_us);
  void advance_to(uint64_t t_us);
  void set_measured(int32_t left_counts, int32_t right_counts, bool left_alive, bool right_alive,
                    float battery_v);
  void report_fatal(FatalFault f) { fatal_ = f; }
  void set_ap_up(bool up) { ap_up_ = up; }
  void legacy_disconnected() { legacy_parser_.reset(); }

  Outputs outputs() const;
  bool led() const;
  uint8_t led_code() const;  // cfg::LedCode of the status shown (when not syncing)
  uint64_t now_us() const { return now_; }
  uint32_t accepted() const { return accepted_; }
  uint16_t rejected(uint8_t reason) const { return reason < cfg::kReasonCount ? rejected_[reason] : 0; }
  uint32_t flags() const;

  // Outgoing packets, oldest first. Returns the size (0: none) and fills kind/peer.
  size_t pop_outgoing(uint8_t* kind, uint64_t* peer, uint8_t* buf, size_t cap);
  uint8_t outgoing_count() const { return out_count_; }

 private:
  void tick();
  void reject(uint8_t reason);
  void handle_udp(const uint8_t* data, size_t n, uint64_t peer);
  void handle_legacy(const LegacyFrame& f);
  bool check_seq(uint32_t seq, uint32_t* last, bool* have);
  void accept_window(const WindowMsg& m, uint32_t seq);
  Window* new_window();
  void clear_windows();
  void torque(bool on);
  void play();
  void send(uint8_t kind, uint64_t peer, const uint8_t* buf, size_t n);
  void send_session(uint8_t result, uint32_t granted, uint32_t nonce, uint64_t peer);
  void send_legacy(uint8_t type, const uint8_t* data, size_t len);
  void send_legacy_text(const char* text);
  void send_telemetry();
  Shape measured_shape() const;
  bool motion_source_busy_for_legacy() const;

  uint64_t now_ = 0;
  uint64_t next_tick_ = 0;
  uint32_t tick_count_ = 0;

  // actuation
  bool torque_on_ = false;
  Shape target_{};
  Shape cmd_{};
  bool slew_limited_ = false;
  bool clamped_ = false;
  bool starved_ = false;
  bool failsafe_ = false;
  bool have_command_ = false;
  uint64_t last_cmd_us_ = 0;
  uint32_t source_seq_ = 0;

  // windows
  Window win_[kWindowSlots];
  uint32_t order_ = 0;

  // session
  bool session_ = false;
  uint32_t session_id_ = 0;
  uint32_t session_nonce_ = 0;
  uint64_t owner_peer_ = 0;
  uint64_t owner_last_us_ = 0;
  uint32_t session_counter_ = 0;
  uint32_t last_window_seq_ = 0;
  bool have_window_seq_ = false;
  uint32_t last_ctrl_seq_ = 0;
  bool have_ctrl_seq_ = false;
  uint64_t last_window_rx_us_ = 0;
  uint32_t tx_seq_ = 0;

  // legacy
  LegacyParser legacy_parser_;
  bool legacy_active_ = false;
  uint64_t legacy_last_us_ = 0;
  uint64_t legacy_end_us_ = 0;
  uint32_t legacy_counter_ = 0;

  // measurements and health
  int32_t meas_counts_[2] = {0, 0};
  bool meas_alive_[2] = {false, false};
  bool meas_ever_ = false;
  uint64_t meas_us_ = 0;
  float battery_v_ = 0.0f;
  uint64_t stuck_since_[2] = {0, 0};
  bool stuck_[2] = {false, false};

  // LED and faults
  bool ap_up_ = false;
  FatalFault fatal_ = kFatalNone;
  bool sync_pending_ = false;
  uint64_t sync_start_us_ = 0;
  uint16_t sync_count_ = 0;

  // counters
  uint32_t accepted_ = 0;
  uint16_t rejected_[cfg::kReasonCount] = {};

  // outbox ring
  struct Out {
    uint8_t kind;
    uint8_t len;
    uint64_t peer;
    uint8_t data[kOutMax];
  };
  Out out_[kOutSlots];
  uint8_t out_head_ = 0;
  uint8_t out_count_ = 0;
  uint32_t out_dropped_ = 0;
};

// Conversions between shape units and actuator units (robot description calibration).
int32_t left_counts(float a_rad);
int32_t right_counts(float a_rad);
int32_t actuator_command(float d_m);
float left_rad(int32_t counts);
float right_rad(int32_t counts);
float actuator_d(int32_t command);

}  // namespace amb
