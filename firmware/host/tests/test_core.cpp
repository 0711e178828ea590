// Host unit tests of the firmware core (doctest, Debian's doctest-dev). The protocol
// vectors are the shared ones (shared/vectors/protocol_v2.json, via vectors_to_cpp.py).
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <stdint.h>
#include <string.h>

#include <string>
#include <vector>

#include "core.h"
#include "legacy.h"
#include "v2.h"
#include "wire.h"

using namespace amb;

struct ValidVector {
  const char* name;
  int host_to_robot;
  int type;
  const char* hex;
  uint32_t session, seq;
  const int64_t* values;
  size_t n;
};
struct InvalidVector {
  const char* name;
  const char* hex;
  int reason;
};
#include "vectors.inc"

static std::vector<uint8_t> unhex(const char* h) {
  std::vector<uint8_t> out;
  for (size_t i = 0; h[i] && h[i + 1]; i += 2) {
    auto nib = [](char c) { return c <= '9' ? c - '0' : c - 'a' + 10; };
    out.push_back(uint8_t(nib(h[i]) * 16 + nib(h[i + 1])));
  }
  return out;
}

TEST_CASE("crc32 is CRC-32/IEEE") {
  const char* s = "123456789";
  CHECK(crc32(reinterpret_cast<const uint8_t*>(s), 9) == 0xCBF43926u);
}

TEST_CASE("shared vectors: host->robot messages decode to the raw fields") {
  for (const auto& v : kValid) {
    if (!v.host_to_robot) continue;
    CAPTURE(v.name);
    auto d = unhex(v.hex);
    Header h;
    REQUIRE(parse_header(d.data(), d.size(), &h) == kOk);
    CHECK(h.type == v.type);
    CHECK(h.session == v.session);
    CHECK(h.seq == v.seq);
    std::vector<int64_t> got;
    if (h.type == cfg::kMsgClaim) {
      ClaimMsg m;
      REQUIRE(parse_claim(h, &m) == kOk);
      got = {m.client_nonce, m.takeover};
    } else if (h.type == cfg::kMsgWindow) {
      WindowMsg m;
      REQUIRE(parse_window(h, &m) == kOk);
      got = {int64_t(m.start_us), m.period_us, m.relative, m.count};
      for (int i = 0; i < m.count; ++i) {
        got.push_back(m.a_l[i]);
        got.push_back(m.a_r[i]);
        got.push_back(m.d[i]);
      }
    } else if (h.type == cfg::kMsgSync) {
      uint8_t p;
      REQUIRE(parse_sync(h, &p) == kOk);
      got = {p};
    } else if (h.type == cfg::kMsgTorque) {
      bool on;
      REQUIRE(parse_torque(h, &on) == kOk);
      got = {on};
    } else if (h.type == cfg::kMsgPing) {
      uint64_t t;
      REQUIRE(parse_ping(h, &t) == kOk);
      got = {int64_t(t)};
    } else if (h.type == cfg::kMsgRelease) {
      REQUIRE(parse_release(h) == kOk);
    }
    CHECK(got == std::vector<int64_t>(v.values, v.values + (h.type == cfg::kMsgRelease ? 0 : v.n)));
  }
}

TEST_CASE("shared vectors: robot->host messages encode to the same bytes") {
  for (const auto& v : kValid) {
    if (v.host_to_robot) continue;
    CAPTURE(v.name);
    const int64_t* x = v.values;
    uint8_t buf[300];
    size_t n = 0;
    if (v.type == cfg::kMsgSession) {
      n = encode_session(uint8_t(x[0]), uint32_t(x[1]), uint32_t(x[2]), uint64_t(x[3]), v.session,
                         v.seq, buf, sizeof buf);
    } else if (v.type == cfg::kMsgPong) {
      n = encode_pong(uint64_t(x[0]), uint64_t(x[1]), v.session, v.seq, buf, sizeof buf);
    } else if (v.type == cfg::kMsgTelemetry) {
      TelemetryMsg t;
      t.t_robot_us = uint64_t(x[0]);
      t.last_window_seq = uint32_t(x[1]);
      t.last_window_rx_us = uint64_t(x[2]);
      t.a_l_measured = int16_t(x[3]);
      t.a_r_measured = int16_t(x[4]);
      t.d_measured = uint16_t(x[5]);
      t.a_l_commanded = int16_t(x[6]);
      t.a_r_commanded = int16_t(x[7]);
      t.d_commanded = uint16_t(x[8]);
      t.battery_mv = uint16_t(x[9]);
      t.flags = uint32_t(x[10]);
      t.led = uint8_t(x[11]);
      t.sync_count = uint16_t(x[12]);
      t.sync_start_us = uint64_t(x[13]);
      t.accepted = uint32_t(x[14]);
      for (int i = 0; i < cfg::kReasonCount; ++i) t.rejected[i] = uint16_t(x[15 + i]);
      n = encode_telemetry(t, v.session, v.seq, buf, sizeof buf);
    }
    REQUIRE(n > 0);
    CHECK(std::vector<uint8_t>(buf, buf + n) == unhex(v.hex));
  }
}

static uint8_t firmware_decode(const std::vector<uint8_t>& d) {
  Header h;
  uint8_t r = parse_header(d.data(), d.size(), &h);
  if (r != kOk) return r;
  ClaimMsg c;
  WindowMsg w;
  uint8_t p;
  bool on;
  uint64_t t;
  switch (h.type) {
    case cfg::kMsgClaim: return parse_claim(h, &c);
    case cfg::kMsgWindow: return parse_window(h, &w);
    case cfg::kMsgSync: return parse_sync(h, &p);
    case cfg::kMsgTorque: return parse_torque(h, &on);
    case cfg::kMsgPing: return parse_ping(h, &t);
    case cfg::kMsgRelease: return parse_release(h);
    default: return cfg::kReasonUnknownType;
  }
}

TEST_CASE("shared vectors: malformed datagrams are rejected with the listed reason") {
  for (const auto& v : kInvalid) {
    CAPTURE(v.name);
    CHECK(int(firmware_decode(unhex(v.hex))) == v.reason);
  }
}

TEST_CASE("legacy parser: frames split anywhere, garbage resynchronises") {
  const uint8_t msg[] = {0xFF, 0xFD, 0xCF, 0x08, 0x02, 0x0D, 0x0A, 0xEF, 0xCD};
  const uint8_t junk[] = {0x00, 0xFF, 0xFD, 0x11, 0xFF};
  LegacyParser p;
  LegacyFrame f;
  int frames = 0;
  for (uint8_t b : junk) frames += p.push(b, &f);
  for (uint8_t b : msg) frames += p.push(b, &f);
  CHECK(frames == 1);
  CHECK(f.type == 0x08);
  CHECK(f.len == 0);
  CHECK(p.errors() >= 1);
  // bad tail: counted, then the next frame still parses
  const uint8_t bad[] = {0xFF, 0xFD, 0xCF, 0x02, 0x02, 0x0D, 0x0A, 0xEF, 0x00};
  const uint32_t e0 = p.errors();
  for (uint8_t b : bad) frames += p.push(b, &f);
  CHECK(p.errors() == e0 + 1);
  for (uint8_t b : msg) frames += p.push(b, &f);
  CHECK(frames == 2);
}

namespace {
struct Rig {
  Core core;
  uint32_t session = 0;
  uint32_t seq = 0;
  std::vector<std::vector<uint8_t>> out;
  void drain() {
    uint8_t buf[200];
    uint8_t kind;
    uint64_t peer;
    size_t n;
    while ((n = core.pop_outgoing(&kind, &peer, buf, sizeof buf)) > 0) out.emplace_back(buf, buf + n);
  }
  void send(uint8_t type, const std::vector<uint8_t>& payload, uint64_t t) {
    uint8_t buf[300];
    size_t n = encode_frame(type, session, ++seq, payload.data(), uint16_t(payload.size()), buf,
                            sizeof buf);
    core.deliver(kPortUdp, buf, n, 1, t);
  }
  void start() {
    core.init(0);
    core.set_measured(2300, 1800, true, true, 11.1f);
    send(cfg::kMsgClaim, {1, 0, 0, 0, 0}, 10000);
    drain();
    REQUIRE(!out.empty());
    session = get_u32(out.back().data() + cfg::kHeaderSize + cfg::kOffSessionGrantedSession);
    send(cfg::kMsgTorque, {1}, 20000);
  }
  std::vector<uint8_t> window(uint64_t start_us, int n, float a) {
    std::vector<uint8_t> p(cfg::kSizeWindow + n * cfg::kSizeWindowPoint);
    put_u64(&p[cfg::kOffWindowStart], start_us);
    put_u32(&p[cfg::kOffWindowPeriod], 10000);
    p[cfg::kOffWindowFlags] = 0;
    p[cfg::kOffWindowCount] = uint8_t(n);
    for (int i = 0; i < n; ++i) {
      uint8_t* q = &p[cfg::kSizeWindow + i * cfg::kSizeWindowPoint];
      put_i16(q, angle_raw(a));
      put_i16(q + 2, angle_raw(a));
      put_u16(q + 4, d_raw(0.2f));
    }
    return p;
  }
};
}  // namespace

TEST_CASE("core: session, window playout, failsafe hold after 300 ms") {
  Rig r;
  r.start();
  CHECK(r.core.outputs().torque_on);
  r.send(cfg::kMsgWindow, r.window(50000, 30, 1.0f), 40000);
  CHECK(r.core.accepted() == 3);
  r.core.advance_to(60000);
  CHECK(r.core.outputs().target.a_l == doctest::Approx(1.0f).epsilon(1e-4));
  CHECK((r.core.outputs().flags & cfg::kFlagFailsafe) == 0);
  r.core.advance_to(40000 + cfg::kFailsafeTimeoutUs);
  CHECK((r.core.outputs().flags & cfg::kFlagFailsafe) != 0);
  // duplicate seq and stale seq are dropped
  const uint32_t s = r.seq;
  r.seq = s - 1;
  r.send(cfg::kMsgWindow, r.window(400000, 30, 1.2f), 390000);
  CHECK(r.core.rejected(cfg::kReasonDuplicate) == 1);
  r.seq = s - 2;
  r.send(cfg::kMsgWindow, r.window(400000, 30, 1.2f), 391000);
  CHECK(r.core.rejected(cfg::kReasonStale) == 1);
}

TEST_CASE("core: the slew limit bounds every step") {
  Rig r;
  r.start();
  r.send(cfg::kMsgWindow, r.window(50000, 30, cfg::kAMaxRad), 40000);
  Shape prev = r.core.outputs().commanded;
  for (uint64_t t = 50000; t < 300000; t += 10000) {
    r.core.advance_to(t);
    const Shape c = r.core.outputs().commanded;
    CHECK(c.a_l - prev.a_l <= cfg::kServoSpeedRadPerS * 0.01f + 1e-6f);
    prev = c;
  }
  CHECK((r.core.outputs().flags & cfg::kFlagSlewLimited) != 0);
}

TEST_CASE("core: LED shows the sync bits after a sync command") {
  Rig r;
  r.start();
  r.send(cfg::kMsgSync, {0}, 100000);
  for (int i = 0; i < cfg::kLedSyncLen; ++i) {
    r.core.advance_to(100000 + uint64_t(i) * cfg::kLedSyncBitPeriodUs + 50000);
    CHECK(r.core.led() == (cfg::kLedSyncBits[i] != 0));
  }
}

TEST_CASE("calibration round trip: counts <-> rad") {
  for (int32_t c = cfg::kLeftMinCounts; c <= cfg::kLeftMaxCounts; c += 13)
    CHECK(left_counts(left_rad(c)) == c);
  for (int32_t c = cfg::kRightMinCounts; c <= cfg::kRightMaxCounts; c += 13)
    CHECK(right_counts(right_rad(c)) == c);
  CHECK(actuator_command(actuator_d(500)) == 500);
}
