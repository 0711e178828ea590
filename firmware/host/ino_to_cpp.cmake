# arduino-cli compiles a .ino as C++ with Arduino.h included first; do the same.
file(READ ${INO} body)
file(WRITE ${OUT} "#include <Arduino.h>\n#line 1 \"amoebot.ino\"\n${body}")
