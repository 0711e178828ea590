// libFuzzer target: the legacy TCP stream parser and the core's legacy handlers. The
// input is the byte stream itself, delivered in chunks whose sizes come from the input.
#include <stddef.h>
#include <stdint.h>

#include "core.h"

using namespace amb;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static Core core;
  core.init(0);
  core.set_measured(2300, 1800, true, true, 11.1f);
  const uint8_t on[] = {0xFF, 0xFD, 0xCF, 0x02, 0x02, 0x0D, 0x0A, 0xEF, 0xCD};
  core.deliver(kPortLegacy, on, sizeof on, 0, 1000);
  size_t i = 0;
  uint64_t t = 2000;
  uint8_t kind;
  uint64_t peer;
  uint8_t buf[200];
  while (i < size) {
    const size_t chunk = 1 + (data[i] % 64);
    const size_t take = chunk < size - i ? chunk : size - i;
    core.deliver(kPortLegacy, data + i, take, 0, t);
    t += 7000;
    core.advance_to(t);
    while (core.pop_outgoing(&kind, &peer, buf, sizeof buf)) {
    }
    const Outputs o = core.outputs();
    if (o.left_goal_counts < cfg::kLeftMinCounts || o.left_goal_counts > cfg::kLeftMaxCounts ||
        o.right_goal_counts < cfg::kRightMinCounts || o.right_goal_counts > cfg::kRightMaxCounts)
      __builtin_trap();
    i += take;
  }
  return 0;
}
