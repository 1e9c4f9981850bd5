#pragma once
// The connection front's socket-level steps (tools/http_server.cc): non-blocking
// sockets, the JSON refusals sent before closing, and the parse of a request head
// that decides whether its body must be read before a worker gets it. No httplib.
#include <chrono>
#include <cstddef>
#include <string>

namespace dnd::internal {

using Clock = std::chrono::steady_clock;

// `seconds` from now.
Clock::time_point After(double seconds);

void SetNonBlocking(int fd, bool on);
// Shuts the socket down both ways and closes it.
void CloseSocket(int fd);

// A complete HTTP/1.1 answer with {"error": message} as its body and
// "Connection: close".
std::string RefusalText(int status, const char* reason, const std::string& message);
// A short answer sent without blocking (best effort: the peer may not be reading),
// then the connection is closed.
void RefuseAndClose(int fd, int status, const char* reason, const std::string& message);

// What the reader needs from a complete head [0, head_end): the number of header lines
// and whether to wait for a declared body of `body_bytes` (false: hand it over now and
// let httplib decide: no or a bad Content-Length, chunked, encoded, Expect: 100-continue).
struct HeadInfo {
  int header_lines = 0;
  bool wait_for_body = false;
  std::size_t body_bytes = 0;
};
HeadInfo ParseHead(const std::string& buf, std::size_t head_end);

}  // namespace dnd::internal
