// Log lines on stderr in the form journald understands: "<priority>allegro-fw: message"
// (sd-daemon(3) prefixes; a terminal shows them as they are). Never called from the control
// cycle: the loop reports through counters and snapshots, the publisher thread logs.
#pragma once

#include <cstdarg>
#include <cstdio>

namespace allegro {

enum class LogLevel : int { kError = 3, kWarning = 4, kNotice = 5, kInfo = 6, kDebug = 7 };

#if defined(__GNUC__)
__attribute__((format(printf, 2, 3)))
#endif
inline void
Log(LogLevel level, const char* format, ...) {
  char line[2048];
  va_list args;
  va_start(args, format);
  std::vsnprintf(line, sizeof(line), format, args);
  va_end(args);
  // one line per call whatever a message carries: a control character (a newline in a sender
  // name from the network would start a forged journald line with its own "<0>" priority)
  // becomes '?'
  for (char* c = line; *c != '\0'; ++c) {
    if (static_cast<unsigned char>(*c) < 0x20 || *c == 0x7f) *c = '?';
  }
  // one fprintf per line so concurrent threads never interleave inside a line
  std::fprintf(stderr, "<%d>allegro-fw: %s\n", static_cast<int>(level), line);
}

}  // namespace allegro
