#pragma once
// cpp-httplib's Server with the connection limits that Debian's libcpp-httplib 0.11
// lacks (issue 23, defects 3 and 4): it reads request headers with no limit on their
// number or size (a 64 MB header flood kept 0.9 GB) and with a timeout per read, not
// per request, on one pool thread per connection (38 clients sending a header byte
// every 2 s took every thread).
//
// Here one reader thread reads every connection's request head, and its body when it
// declares a Content-Length, without blocking (epoll), under a size cap, a header count
// and a total deadline; only a complete request goes to a worker thread, which hands it
// to httplib's request processing (routing, handlers, the answer) from memory. Slow
// clients therefore hold no worker, and keep-alive connections wait in the reader too.
// Refusals are answered with a JSON body and the connection closed:
//   431 head larger than max_head_bytes or more than max_headers header lines
//   408 head (or declared body) not complete within head_timeout_s (body_timeout_s)
//   503 max_connections open, or bodies being received past max_buffered_bytes
// Internal to tools/: include it last (OpenSSL's headers, pulled in by httplib, define
// macros that break Eigen's).
#include <atomic>
#include <cstddef>
#include <memory>
#include <string>

// Debian's libcpp-httplib.so is built with these features; the header's class
// layouts depend on them, so they must match the library.
#define CPPHTTPLIB_OPENSSL_SUPPORT
#define CPPHTTPLIB_ZLIB_SUPPORT
#define CPPHTTPLIB_BROTLI_SUPPORT
#include <httplib.h>

namespace dnd {

struct HttpLimits {
  std::size_t max_head_bytes = 64u << 10;  // request line + headers + blank line
  int max_headers = 100;                   // header lines
  double head_timeout_s = 10;              // from a request's first byte to its blank line
  double body_timeout_s = 30;              // to receive a declared body; to send an answer
  double read_timeout_s = 5;               // a worker's wait for one read or write
  double keep_alive_timeout_s = 5;         // an idle keep-alive connection is closed after this
  int keep_alive_max_count = 100;          // requests per connection
  int max_connections = 1024;              // open at once (beyond: 503 and close)
  int workers = 8;                         // threads running httplib's request processing
  std::size_t max_body_bytes = 32u << 20;  // larger declared bodies go to httplib (413)
  std::size_t max_buffered_bytes = 256u << 20;  // declared bodies being received, all connections
};

class HttpServer : public httplib::Server {
 public:
  HttpServer();
  ~HttpServer() override;
  // Before listen_after_bind(). Sets httplib's own keep-alive and payload settings too.
  void SetLimits(const HttpLimits& limits);
  const HttpLimits& limits() const { return limits_; }
  // Linux lets a listening socket be listened on again to change its backlog (the
  // library's compiled-in backlog is 5).
  bool SetListenBacklog(int backlog);

  struct Counters {
    long long open = 0;          // connections open now
    long long too_large = 0;     // 431
    long long timed_out = 0;     // 408
    long long full = 0;          // 503 at the connection level
  };
  Counters counters() const;

  // For fuzzing and tests, without a socket: the bytes the server answers to `request`
  // (as a client sends them) on one connection: the head limits above, then httplib's
  // request processing and the handlers. "" where the server would wait for more.
  std::string AnswerInMemory(const std::string& request);

 private:
  class Front;
  // Called by httplib's accept loop (through a task queue that runs it inline): hands
  // the socket to the reader and returns at once.
  bool process_and_close_socket(socket_t sock) override;
  HttpLimits limits_;
  std::unique_ptr<Front> front_;
};

}  // namespace dnd
