// Copy to arduino_secrets.h (git-ignored; never commit it) and edit. The build refuses an
// empty passphrase, one shorter than 8 characters (WPA2), or this example's values.
// Alternatively pass -DAMB_AP_SSID='"..."' -DAMB_AP_PASS='"..."' as build flags.
#pragma once
#define SECRET_SSID "AmoeBot-01"
#define SECRET_PASS "change-me-please"
