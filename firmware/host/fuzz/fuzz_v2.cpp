// libFuzzer target: the v2 decoders and the core's UDP path. Inputs are split into
// length-prefixed datagrams; a datagram whose first byte is odd gets the granted session
// and a correct CRC patched in, so the fuzzer reaches the payload checks behind them.
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "core.h"
#include "v2.h"
#include "wire.h"

using namespace amb;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // 1) the pure decoders on the raw input
  Header h;
  if (parse_header(data, size, &h) == kOk) {
    ClaimMsg c;
    WindowMsg w;
    uint8_t p;
    bool on;
    uint64_t t;
    parse_claim(h, &c);
    parse_window(h, &w);
    parse_sync(h, &p);
    parse_torque(h, &on);
    parse_ping(h, &t);
    parse_release(h);
  }
  // 2) the core, with a session claimed and torque on
  static Core core;
  core.init(0);
  core.set_measured(2300, 1800, true, true, 11.1f);
  uint8_t buf[320];
  const uint8_t claim[5] = {1, 0, 0, 0, 0};
  core.deliver(kPortUdp, buf, encode_frame(cfg::kMsgClaim, 0, 1, claim, 5, buf, sizeof buf), 1,
               1000);
  uint8_t kind;
  uint64_t peer;
  uint8_t reply[200];
  const size_t rn = core.pop_outgoing(&kind, &peer, reply, sizeof reply);
  const uint32_t session = rn ? get_u32(reply + cfg::kHeaderSize + cfg::kOffSessionGrantedSession) : 0;
  const uint8_t on1[1] = {1};
  core.deliver(kPortUdp, buf, encode_frame(cfg::kMsgTorque, session, 2, on1, 1, buf, sizeof buf),
               1, 2000);
  uint64_t t_us = 3000;
  size_t i = 0;
  while (i + 2 <= size) {
    const size_t n = data[i] | (size_t(data[i + 1] & 0x01) << 8);
    i += 2;
    const size_t take = n < size - i ? n : size - i;
    if (take > sizeof buf) break;
    memcpy(buf, data + i, take);
    if (take >= cfg::kHeaderSize + cfg::kCrcSize && (data[i - 2] & 1)) {
      put_u16(buf, cfg::kMagic);
      buf[2] = cfg::kVersion;
      put_u32(buf + cfg::kOffHeaderSession, session);
      put_u16(buf + cfg::kOffHeaderLength, uint16_t(take - cfg::kHeaderSize - cfg::kCrcSize));
      put_u32(buf + take - 4, crc32(buf, take - 4));
    }
    t_us += (data[i - 1] >> 1) * 4000u;
    core.deliver(kPortUdp, buf, take, 1, t_us);
    core.advance_to(t_us + 5000);
    while (core.pop_outgoing(&kind, &peer, reply, sizeof reply)) {
    }
    const Outputs o = core.outputs();
    // invariants: the commanded shape never leaves the limits
    if (o.commanded.a_l < cfg::kAMinRad - 1e-4f || o.commanded.a_l > cfg::kAMaxRad + 1e-4f ||
        o.commanded.d < cfg::kDMinM - 1e-6f || o.commanded.d > cfg::kDMaxM + 1e-6f) {
      if (o.torque_on) __builtin_trap();
    }
    i += take;
  }
  return 0;
}
