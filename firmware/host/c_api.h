/* C ABI of the firmware core for the host build (SITL): loaded by ctypes from
 * amoebot/firmware/_core*.so (see firmware/sitl.py). The caller owns the core's memory
 * (amb_core_size() bytes, 8-byte aligned); no function allocates. Times are robot-clock
 * microseconds; shapes (a_L rad, a_R rad, D m). */
#ifndef AMB_C_API_H
#define AMB_C_API_H
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define AMB_ABI_VERSION 1u

typedef struct {
  int32_t torque_on;
  int32_t left_goal_counts;
  int32_t right_goal_counts;
  int32_t actuator_command;
  int32_t actuator_pulse_us;
  float target[3];
  float commanded[3];
  float measured[3];
  uint32_t flags;
  uint32_t source_seq;
} amb_outputs_t;

uint32_t amb_abi_version(void);
size_t amb_core_size(void);
void amb_init(void* core, uint64_t t_us);
void amb_deliver(void* core, uint32_t kind, const uint8_t* data, size_t n, uint64_t peer,
                 uint64_t t_us);
void amb_advance_to(void* core, uint64_t t_us);
void amb_set_measured(void* core, int32_t left_counts, int32_t right_counts, int32_t left_alive,
                      int32_t right_alive, float battery_v);
void amb_outputs(const void* core, amb_outputs_t* out);
int32_t amb_led(const void* core);
int32_t amb_led_code(const void* core);
uint64_t amb_now_us(const void* core);
size_t amb_pop_outgoing(void* core, uint32_t* kind, uint64_t* peer, uint8_t* buf, size_t cap);
uint32_t amb_accepted(const void* core);
uint32_t amb_rejected(const void* core, uint32_t reason);
void amb_report_fatal(void* core, int32_t code);
void amb_set_ap_up(void* core, int32_t up);

/* Codec entry points for the shared test vectors: parse a datagram, return kOk (255) or
 * the reject reason; fields of window/claim/... are written as raw integers into
 * out[0..cap) in protocol.toml field order (points flattened), *n_out set. */
uint32_t amb_v2_decode(const uint8_t* data, size_t n, uint32_t* type, uint32_t* session,
                       uint32_t* seq, int64_t* out, size_t cap, size_t* n_out);

#ifdef __cplusplus
}
#endif
#endif
