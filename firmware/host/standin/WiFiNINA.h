// STAND-IN for type checking only (see README.md): the WiFiNINA calls the HAL makes.
#pragma once
#include <Arduino.h>
#include <stdint.h>

enum wl_status_t {
  WL_NO_SHIELD = 255,
  WL_IDLE_STATUS = 0,
  WL_CONNECTED = 3,
  WL_AP_LISTENING = 7,
  WL_AP_CONNECTED = 8,
  WL_AP_FAILED = 9,
};

class WiFiClass {
 public:
  const char* firmwareVersion();
  uint8_t beginAP(const char* ssid, const char* passphrase);
  void config(IPAddress local_ip);
  void noLowPowerMode();
  uint8_t status();
};
extern WiFiClass WiFi;

class WiFiClient : public Stream {
 public:
  WiFiClient();
  int available() override;
  int read() override;
  int read(uint8_t* buf, size_t size);
  size_t write(uint8_t) override;
  size_t write(const uint8_t* buf, size_t size) override;
  uint8_t connected();
  void stop();
  explicit operator bool();
};

class WiFiServer {
 public:
  explicit WiFiServer(uint16_t port);
  void begin();
  WiFiClient available(uint8_t* status = nullptr);
};
