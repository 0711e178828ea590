// Credentials for the host type check only; the board build refuses to use this file.
#pragma once
#define SECRET_SSID "AmoeBot-typecheck"
#define SECRET_PASS "typecheck-only-passphrase"
