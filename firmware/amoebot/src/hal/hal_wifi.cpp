// Communications task: owns every WiFi call (WiFiNINA is not thread-safe). Access point,
// v2 over UDP, the legacy protocol on TCP port 80, outgoing packets from the core.
#include <Arduino.h>
#include <FreeRTOS_SAMD21.h>
#include <WiFiNINA.h>
#include <WiFiUdp.h>

#include "hal_shared.h"
#include "secrets_check.h"

namespace amb_hal {

namespace {
WiFiUDP g_udp;
WiFiServer g_server(amb::cfg::kLegacyTcpPort);
WiFiClient g_client;
// Peers are named by an opaque 64-bit id: IPv4 address << 16 | UDP port.
uint64_t peer_id(IPAddress ip, uint16_t port) { return (uint64_t(uint32_t(ip)) << 16) | port; }
IPAddress peer_ip(uint64_t peer) { return IPAddress(uint32_t(peer >> 16)); }
uint16_t peer_port(uint64_t peer) { return uint16_t(peer & 0xFFFF); }
}  // namespace

bool wifi_setup() {
  Serial.print("NINA firmware ");
  Serial.println(WiFi.firmwareVersion());  // log it: old nina-fw has AP bugs (PITFALLS)
  WiFi.config(IPAddress(192, 168, 4, 1));
  uint8_t status = WL_IDLE_STATUS;
  for (int attempt = 0; attempt < 5 && status != WL_AP_LISTENING; ++attempt) {
    status = WiFi.beginAP(secrets::kSsid, secrets::kPass);  // fails intermittently: retry
    if (status != WL_AP_LISTENING) delay(1000);              // scheduler not running yet
  }
  WiFi.noLowPowerMode();  // low-power mode adds ~200 ms of latency (PITFALLS)
  g_udp.begin(amb::cfg::kUdpPort);
  g_server.begin();
  return status == WL_AP_LISTENING;
}

void comms_task(void*) {
  static uint8_t buf[amb::cfg::kMaxDatagram + 1];
  TickType_t last = xTaskGetTickCount();
  for (;;) {
    // v2: a bounded number of datagrams per cycle, so the NINA is never hammered
    for (uint32_t i = 0; i < kUdpReadsPerCycle; ++i) {
      const int size = g_udp.parsePacket();
      if (size <= 0) break;
      const int n = g_udp.read(buf, sizeof buf);
      const uint64_t peer = peer_id(g_udp.remoteIP(), g_udp.remotePort());
      CoreLock lock;
      g_core.deliver(amb::kPortUdp, buf, n > 0 ? size_t(n) : 0, peer, now_us());
    }
    // legacy: one TCP client at a time
    if (!g_client || !g_client.connected()) {
      if (g_client) {
        g_client.stop();
        CoreLock lock;
        g_core.legacy_disconnected();
      }
      g_client = g_server.available();
    }
    if (g_client && g_client.available() > 0) {
      const int n = g_client.read(buf, sizeof buf);
      if (n > 0) {
        CoreLock lock;
        g_core.deliver(amb::kPortLegacy, buf, size_t(n), 0, now_us());
      }
    }
    // outgoing
    for (;;) {
      uint8_t kind = 0;
      uint64_t peer = 0;
      size_t n;
      {
        CoreLock lock;
        n = g_core.pop_outgoing(&kind, &peer, buf, sizeof buf);
      }
      if (n == 0) break;
      if (kind == amb::kPortUdp) {
        g_udp.beginPacket(peer_ip(peer), peer_port(peer));
        g_udp.write(buf, n);
        g_udp.endPacket();
      } else if (g_client && g_client.connected()) {
        g_client.write(buf, n);
      }
    }
    watchdog_alive(kAliveComms);
    vTaskDelayUntil(&last, pdMS_TO_TICKS(5));
  }
}

}  // namespace amb_hal
