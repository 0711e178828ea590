# arduino-cli sketch project file: `arduino-cli compile --profile amoebot` (amoebot flash
# does this). Versions pinned from shared/ROBOT.md.
profiles:
  amoebot:
    notes: AmoeBot on the Arduino MKR WiFi 1010
    fqbn: arduino:samd:mkrwifi1010
    platforms:
      - platform: arduino:samd (1.8.14)
    libraries:
      - WiFiNINA (2.1.0)
      - Arduino_SpiNINA (0.0.2)
      - Dynamixel2Arduino (0.8.0)
      - DynamixelShield (0.2.6)
      - Servo (1.3.0)
      - FreeRTOS_SAMD21 (2.3.0)
default_profile: amoebot
