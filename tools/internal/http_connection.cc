#include "tools/internal/http_connection.h"

#include <fcntl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cctype>
#include <cstring>

#include <nlohmann/json.hpp>

namespace dnd::internal {
namespace {

bool StartsWithNoCase(const std::string& s, std::size_t at, const char* prefix) {
  const std::size_t n = std::strlen(prefix);
  if (s.size() < at + n) return false;
  for (std::size_t i = 0; i < n; ++i)
    if (std::tolower(static_cast<unsigned char>(s[at + i])) != prefix[i]) return false;
  return true;
}

}  // namespace

Clock::time_point After(double seconds) {
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}

void SetNonBlocking(int fd, bool on) {
  const int flags = ::fcntl(fd, F_GETFL, 0);
  if (flags >= 0) ::fcntl(fd, F_SETFL, on ? (flags | O_NONBLOCK) : (flags & ~O_NONBLOCK));
}

void CloseSocket(int fd) {
  ::shutdown(fd, SHUT_RDWR);
  ::close(fd);
}

std::string RefusalText(int status, const char* reason, const std::string& message) {
  const std::string body = nlohmann::json{{"error", message}}.dump();
  return "HTTP/1.1 " + std::to_string(status) + " " + reason + "\r\nContent-Type: application/json\r\nContent-Length: " +
         std::to_string(body.size()) + "\r\nConnection: close\r\n\r\n" + body;
}

void RefuseAndClose(int fd, int status, const char* reason, const std::string& message) {
  const std::string answer = RefusalText(status, reason, message);
  (void)::send(fd, answer.data(), answer.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
  // Unread request bytes make close() send a reset, which can discard the answer on
  // the client's side before it reads it: read off what is there first (bounded).
  ::shutdown(fd, SHUT_WR);
  char sink[4096];
  for (int i = 0; i < 16 && ::recv(fd, sink, sizeof(sink), MSG_DONTWAIT) > 0; ++i) {
  }
  ::close(fd);
}


HeadInfo ParseHead(const std::string& buf, std::size_t head_end) {
  HeadInfo info;
  bool length_ok = false, other = false;
  int lengths = 0;
  std::size_t line = buf.find("\r\n");  // end of the request line
  while (line != std::string::npos) {
    const std::size_t start = line + 2;
    if (start >= head_end - 2) break;  // the blank line
    const std::size_t end = buf.find("\r\n", start);
    ++info.header_lines;
    if (StartsWithNoCase(buf, start, "content-length:")) {
      ++lengths;
      std::size_t i = start + 15;
      while (i < end && (buf[i] == ' ' || buf[i] == '\t')) ++i;
      std::size_t value = 0;
      const std::size_t digits_from = i;
      while (i < end && buf[i] >= '0' && buf[i] <= '9' && value < (std::size_t{1} << 40))
        value = value * 10 + static_cast<std::size_t>(buf[i++] - '0');
      while (i < end && (buf[i] == ' ' || buf[i] == '\t')) ++i;
      length_ok = i == end && i > digits_from;
      info.body_bytes = value;
    } else if (StartsWithNoCase(buf, start, "transfer-encoding:") || StartsWithNoCase(buf, start, "expect:")) {
      other = true;
    } else if (StartsWithNoCase(buf, start, "content-encoding:")) {
      std::string value = buf.substr(start + 17, end - start - 17);
      value.erase(0, value.find_first_not_of(" \t"));
      value.erase(value.find_last_not_of(" \t") + 1);
      if (value != "identity") other = true;
    }
    line = end;
  }
  info.wait_for_body = lengths == 1 && length_ok && !other && info.body_bytes > 0;
  return info;
}

}  // namespace dnd::internal
