// Build-time refusal of unusable access-point credentials (no runtime cost).
// Reads AMB_AP_SSID/AMB_AP_PASS (build flags) or SECRET_SSID/SECRET_PASS from the
// git-ignored arduino_secrets.h next to the sketch.
#pragma once

#if defined(AMB_AP_PASS)
#ifndef AMB_AP_SSID
#define AMB_AP_SSID "AmoeBot"
#endif
#elif defined(AMB_STANDIN_TYPECHECK)
#include "standin_typecheck_credentials.h"  // host type check only (firmware/host/standin)
#define AMB_AP_SSID SECRET_SSID
#define AMB_AP_PASS SECRET_PASS
#elif __has_include("../../arduino_secrets.h")
#include "../../arduino_secrets.h"
#define AMB_AP_SSID SECRET_SSID
#define AMB_AP_PASS SECRET_PASS
#else
#error "no WiFi credentials: copy firmware/amoebot/arduino_secrets.example.h to arduino_secrets.h and edit it"
#endif

namespace amb_hal {
namespace secrets {
constexpr unsigned length(const char* s) {
  unsigned n = 0;
  while (s[n] != '\0') ++n;
  return n;
}
constexpr bool same(const char* a, const char* b) {
  unsigned i = 0;
  while (a[i] != '\0' && a[i] == b[i]) ++i;
  return a[i] == b[i];
}
constexpr const char* kSsid = AMB_AP_SSID;
constexpr const char* kPass = AMB_AP_PASS;
static_assert(length(kSsid) >= 1 && length(kSsid) <= 32, "AP SSID must be 1..32 characters");
static_assert(length(kPass) >= 8, "WPA2 passphrase must have at least 8 characters");
static_assert(length(kPass) <= 63, "WPA2 passphrase must have at most 63 characters");
static_assert(!same(kPass, "change-me-please"), "set your own passphrase (not the example's)");
static_assert(!same(kPass, "password") && !same(kPass, "12345678") && !same(kPass, "amoebot1") &&
                  !same(kPass, "AmoeBot1"),
              "passphrase is a well-known default: choose another");
}  // namespace secrets
}  // namespace amb_hal
