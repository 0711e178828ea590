// AmoeBot firmware for the Arduino MKR WiFi 1010 (SAMD21 + NINA-W102).
//
// Everything the robot decides lives in the portable core (src/core, C++17, no heap,
// no OS calls, tested on the host); everything that touches hardware lives in the HAL
// (src/hal, the only files that include Arduino, WiFiNINA, Dynamixel or FreeRTOS
// headers). Build and upload with `amoebot flash` (docs/firmware.md).
//
// Before building: copy arduino_secrets.example.h to arduino_secrets.h (git-ignored) and
// set the access point's SSID and WPA2 passphrase (8+ characters, not the example's).
#include "src/hal/hal.h"

void setup() { amb_hal::start(); }  // creates the FreeRTOS tasks and starts the scheduler

void loop() { amb_hal::idle(); }  // FreeRTOS_SAMD21 runs loop() as the idle hook
