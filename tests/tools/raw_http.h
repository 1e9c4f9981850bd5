#pragma once
// Raw HTTP over loopback TCP for the service tests that must send what a client
// library would not (half requests, slow bodies, bad framing): one connect, one
// request builder, one reader, one encoder, and the Prometheus text parser of the
// metrics tests, shared by those tests.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

namespace dnd::test {

// A TCP connection to 127.0.0.1:`port`, or -1 when it cannot be made.
inline int ConnectLoopback(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

// `image` in the format of `ext` (".png", ".jpg", ...); "" when OpenCV cannot write it.
inline std::string EncodeImage(const cv::Mat& image, const std::string& ext) {
  std::vector<unsigned char> bytes;
  if (!cv::imencode(ext, image, bytes)) return "";
  return std::string(bytes.begin(), bytes.end());
}

// A w x h image of uniform noise, encoded as `ext`.
inline std::string NoiseImage(int w, int h, const std::string& ext = ".png") {
  cv::Mat image(h, w, CV_8UC3);
  cv::randu(image, 0, 255);
  return EncodeImage(image, ext);
}

// A complete POST of a PNG body to `target`, with `extra_headers` (each ending in
// \r\n) before its Content-Length.
inline std::string RawPngPost(const std::string& target, const std::string& body,
                              const std::string& extra_headers = "") {
  return "POST " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: image/png\r\n" + extra_headers +
         "Content-Length: " + std::to_string(body.size()) + "\r\n\r\n" + body;
}

// What the peer sends on `fd` until it closes, resets, `timeout_s` passes, or (when
// > 0) at least `enough_bytes` have come. Polls in 100 ms receive timeouts.
inline std::string ReadAnswer(int fd, double timeout_s, size_t enough_bytes = 0) {
  timeval tv{0, 100000};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  std::string answer;
  char buffer[8192];
  while (std::chrono::steady_clock::now() < end && (enough_bytes == 0 || answer.size() < enough_bytes)) {
    const ssize_t got = ::recv(fd, buffer, sizeof(buffer), 0);
    if (got > 0) {
      answer.append(buffer, static_cast<size_t>(got));
      continue;
    }
    if (got == 0) break;
    if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) break;  // reset
  }
  return answer;
}

// Every sample of a Prometheus text page (format 0.0.4): "name{labels}" -> value;
// comment and empty lines skipped.
inline std::map<std::string, double> ParsePrometheusText(const std::string& body) {
  std::map<std::string, double> samples;
  std::istringstream lines(body);
  for (std::string line; std::getline(lines, line);) {
    if (line.empty() || line[0] == '#') continue;
    const size_t space = line.rfind(' ');
    samples[line.substr(0, space)] = std::stod(line.substr(space + 1));
  }
  return samples;
}

}  // namespace dnd::test
