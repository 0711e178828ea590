// C ABI over amb::Core for the host build (ctypes binding, see c_api.h).
#include "c_api.h"

#include <new>

#include "../amoebot/src/core/core.h"

using amb::Core;

namespace {
Core* C(void* p) { return static_cast<Core*>(p); }
const Core* C(const void* p) { return static_cast<const Core*>(p); }
void put3(float* dst, const amb::Shape& s) {
  dst[0] = s.a_l;
  dst[1] = s.a_r;
  dst[2] = s.d;
}
}  // namespace

extern "C" {

uint32_t amb_abi_version(void) { return AMB_ABI_VERSION; }
size_t amb_core_size(void) { return sizeof(Core); }
void amb_init(void* core, uint64_t t_us) {
  new (core) Core();
  C(core)->init(t_us);
}
void amb_deliver(void* core, uint32_t kind, const uint8_t* data, size_t n, uint64_t peer,
                 uint64_t t_us) {
  if (kind > amb::kPortLegacy) return;
  C(core)->deliver(static_cast<amb::PortKind>(kind), data, n, peer, t_us);
}
void amb_advance_to(void* core, uint64_t t_us) { C(core)->advance_to(t_us); }
void amb_set_measured(void* core, int32_t l, int32_t r, int32_t l_ok, int32_t r_ok, float v) {
  C(core)->set_measured(l, r, l_ok != 0, r_ok != 0, v);
}
void amb_outputs(const void* core, amb_outputs_t* out) {
  const amb::Outputs o = C(core)->outputs();
  out->torque_on = o.torque_on ? 1 : 0;
  out->left_goal_counts = o.left_goal_counts;
  out->right_goal_counts = o.right_goal_counts;
  out->actuator_command = o.actuator_command;
  out->actuator_pulse_us = o.actuator_pulse_us;
  put3(out->target, o.target);
  put3(out->commanded, o.commanded);
  put3(out->measured, o.measured);
  out->flags = o.flags;
  out->source_seq = o.source_seq;
}
int32_t amb_led(const void* core) { return C(core)->led() ? 1 : 0; }
int32_t amb_led_code(const void* core) { return C(core)->led_code(); }
uint64_t amb_now_us(const void* core) { return C(core)->now_us(); }
size_t amb_pop_outgoing(void* core, uint32_t* kind, uint64_t* peer, uint8_t* buf, size_t cap) {
  uint8_t k = 0;
  const size_t n = C(core)->pop_outgoing(&k, peer, buf, cap);
  if (kind) *kind = k;
  return n;
}
uint32_t amb_accepted(const void* core) { return C(core)->accepted(); }
uint32_t amb_rejected(const void* core, uint32_t reason) {
  return reason < amb::cfg::kReasonCount ? C(core)->rejected(uint8_t(reason)) : 0u;
}
void amb_report_fatal(void* core, int32_t code) {
  if (code == amb::kFatalStackOverflow || code == amb::kFatalMallocFailed ||
      code == amb::kFatalRtos)
    C(core)->report_fatal(static_cast<amb::FatalFault>(code));
}
void amb_set_ap_up(void* core, int32_t up) { C(core)->set_ap_up(up != 0); }

uint32_t amb_v2_decode(const uint8_t* data, size_t n, uint32_t* type, uint32_t* session,
                       uint32_t* seq, int64_t* out, size_t cap, size_t* n_out) {
  using namespace amb;
  *n_out = 0;
  Header h;
  uint8_t r = parse_header(data, n, &h);
  if (r != kOk) return r;
  *type = h.type;
  *session = h.session;
  *seq = h.seq;
  size_t k = 0;
  auto emit = [&](int64_t v) {
    if (k < cap) out[k] = v;
    ++k;
  };
  switch (h.type) {
    case cfg::kMsgClaim: {
      ClaimMsg m;
      if ((r = parse_claim(h, &m)) != kOk) return r;
      emit(m.client_nonce);
      emit(m.takeover ? 1 : 0);
      break;
    }
    case cfg::kMsgWindow: {
      WindowMsg m;
      if ((r = parse_window(h, &m)) != kOk) return r;
      emit(int64_t(m.start_us));
      emit(m.period_us);
      emit(m.relative ? 1 : 0);
      emit(m.count);
      for (uint8_t i = 0; i < m.count; ++i) {
        emit(m.a_l[i]);
        emit(m.a_r[i]);
        emit(m.d[i]);
      }
      break;
    }
    case cfg::kMsgSync: {
      uint8_t p;
      if ((r = parse_sync(h, &p)) != kOk) return r;
      emit(p);
      break;
    }
    case cfg::kMsgTorque: {
      bool on;
      if ((r = parse_torque(h, &on)) != kOk) return r;
      emit(on ? 1 : 0);
      break;
    }
    case cfg::kMsgPing: {
      uint64_t t;
      if ((r = parse_ping(h, &t)) != kOk) return r;
      emit(int64_t(t));
      break;
    }
    case cfg::kMsgRelease:
      if ((r = parse_release(h)) != kOk) return r;
      break;
    default:
      return cfg::kReasonUnknownType;
  }
  *n_out = k;
  return kOk;
}

}  // extern "C"
