#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include <nlohmann/json.hpp>

#include "tools/internal/http_connection.h"
#include "tools/http_server.h"  // last: see there

namespace dnd {
namespace {

using internal::After;
using internal::Clock;
using internal::CloseSocket;
using internal::HeadInfo;
using internal::ParseHead;
using internal::RefuseAndClose;
using internal::RefusalText;
using internal::SetNonBlocking;

thread_local int t_answer_status = 0;  // the last answer's status on this worker (logger)

}  // namespace

// The connection front: one reader thread (epoll) and the workers.
class HttpServer::Front {
 public:
  struct Conn {
    int fd = -1;
    std::string buf;          // received, not yet handed to httplib
    Clock::time_point deadline;
    bool idle = true;         // keep-alive: no byte of the next request yet
    std::size_t head_end = 0; // > 0 once the head is complete
    std::size_t want = 0;     // bytes needed before the request goes to a worker
    std::size_t reserved = 0; // counted in buffered_
    int served = 0;
  };

  Front(HttpServer* owner, const HttpLimits& limits) : owner_(owner), limits_(limits) {}
  ~Front() { Shutdown(); }

  void Start() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (started_) return;
    started_ = true;
    stopping_ = false;
    epoll_ = ::epoll_create1(EPOLL_CLOEXEC);
    wake_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
    epoll_event ev{};
    ev.events = EPOLLIN;
    ev.data.fd = wake_;
    ::epoll_ctl(epoll_, EPOLL_CTL_ADD, wake_, &ev);
    reader_ = std::thread([this] { ReadLoop(); });
    for (int i = 0; i < limits_.workers; ++i) workers_.emplace_back([this] { WorkLoop(); });
  }

  // Stops reading, closes the connections that wait for bytes, lets the workers answer
  // what they hold, and joins every thread.
  void Shutdown() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!started_ || stopping_) return;
      stopping_ = true;
    }
    Wake();
    ready_cv_.notify_all();
    if (reader_.joinable()) reader_.join();
    for (auto& t : workers_)
      if (t.joinable()) t.join();
    workers_.clear();
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto& c : incoming_) Close(c);
    incoming_.clear();
    ::close(epoll_);
    ::close(wake_);
    started_ = false;
  }

  // From httplib's accept loop.
  void Accept(int fd) {
    if (open_.load() >= limits_.max_connections) {
      ++full_;
      RefuseAndClose(fd, 503, "Service Unavailable",
                     "busy: " + std::to_string(limits_.max_connections) + " connections open, retry later");
      return;
    }
    ++open_;
    Conn c;
    c.fd = fd;
    c.deadline = After(limits_.head_timeout_s);
    c.idle = false;  // a new connection must send its first request within head_timeout_s
    Hand(std::move(c));
  }

  HttpServer::Counters counters() const { return {open_.load(), too_large_.load(), timed_out_.load(), full_.load()}; }

 private:
  // A connection to the reader (new, or back from a worker for keep-alive).
  void Hand(Conn c) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!stopping_ && started_) {
        incoming_.push_back(std::move(c));
        c.fd = -1;
      }
    }
    if (c.fd >= 0) {
      Close(c);
      return;
    }
    Wake();
  }

  void Wake() {
    const uint64_t one = 1;
    (void)!::write(wake_, &one, sizeof(one));
  }

  void Close(Conn& c) {
    if (c.fd < 0) return;
    CloseSocket(c.fd);
    c.fd = -1;
    Unreserve(c);
    --open_;
  }
  void Unreserve(Conn& c) {
    if (c.reserved) buffered_ -= c.reserved;
    c.reserved = 0;
  }
  void Refuse(Conn& c, int status, const char* reason, const std::string& message) {
    RefuseAndClose(c.fd, status, reason, message);
    c.fd = -1;
    Unreserve(c);
    --open_;
  }

  void ReadLoop() {
    std::vector<epoll_event> events(256);
    auto next_scan = Clock::now();
    for (;;) {
      const int n = ::epoll_wait(epoll_, events.data(), static_cast<int>(events.size()), 100);
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (stopping_) break;
      }
      for (int i = 0; i < n; ++i) {
        const int fd = events[i].data.fd;
        if (fd == wake_) {
          uint64_t v;
          (void)!::read(wake_, &v, sizeof(v));
          TakeIncoming();
          continue;
        }
        auto it = conns_.find(fd);
        if (it != conns_.end()) OnReadable(it);
      }
      const auto now = Clock::now();
      if (now >= next_scan) {
        next_scan = now + std::chrono::milliseconds(100);
        for (auto it = conns_.begin(); it != conns_.end();) {
          Conn& c = it->second;
          if (now < c.deadline) {
            ++it;
            continue;
          }
          ::epoll_ctl(epoll_, EPOLL_CTL_DEL, c.fd, nullptr);
          if (c.idle) {
            Close(c);  // keep-alive expired: nothing pending
          } else {
            ++timed_out_;
            const bool in_body = c.head_end > 0;
            Refuse(c, 408, "Request Timeout",
                   in_body ? "request body not received within " + Seconds(limits_.body_timeout_s)
                           : "request headers not received within " + Seconds(limits_.head_timeout_s));
          }
          it = conns_.erase(it);
        }
      }
    }
    for (auto& [fd, c] : conns_) Close(c);
    conns_.clear();
  }

  static std::string Seconds(double s) {
    std::string t = std::to_string(s);
    t.erase(t.find_last_not_of('0') + 1);
    if (!t.empty() && t.back() == '.') t.pop_back();
    return t + " s";
  }

  void TakeIncoming() {
    std::deque<Conn> batch;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      batch.swap(incoming_);
    }
    for (auto& c : batch) {
      SetNonBlocking(c.fd, true);
      const int fd = c.fd;
      auto [it, inserted] = conns_.emplace(fd, std::move(c));
      if (!inserted) {  // cannot happen (an fd is open once); be safe
        Close(it->second);
        continue;
      }
      epoll_event ev{};
      ev.events = EPOLLIN | EPOLLRDHUP;
      ev.data.fd = fd;
      if (::epoll_ctl(epoll_, EPOLL_CTL_ADD, fd, &ev) != 0) {
        Close(it->second);
        conns_.erase(it);
        continue;
      }
      // A pipelined request may be complete already.
      if (!it->second.buf.empty()) Progress(it);
    }
  }

  void OnReadable(std::unordered_map<int, Conn>::iterator it) {
    Conn& c = it->second;
    char chunk[16384];
    const ssize_t got = ::recv(c.fd, chunk, sizeof(chunk), 0);
    if (got < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) return;
    if (got <= 0) {  // closed by the peer, or an error
      ::epoll_ctl(epoll_, EPOLL_CTL_DEL, c.fd, nullptr);
      Close(c);
      conns_.erase(it);
      return;
    }
    if (c.idle) {
      c.idle = false;
      c.deadline = After(limits_.head_timeout_s);
    }
    c.buf.append(chunk, static_cast<std::size_t>(got));
    Progress(it);
  }

  // Checks the limits on what `c` holds; hands a complete request to the workers.
  void Progress(std::unordered_map<int, Conn>::iterator it) {
    Conn& c = it->second;
    c.idle = false;
    auto drop = [&](int status, const char* reason, const std::string& message) {
      ::epoll_ctl(epoll_, EPOLL_CTL_DEL, c.fd, nullptr);
      Refuse(c, status, reason, message);
      conns_.erase(it);
    };
    if (c.head_end == 0) {
      const std::size_t search = std::min(c.buf.size(), limits_.max_head_bytes);
      const std::size_t pos = c.buf.substr(0, search).find("\r\n\r\n");
      if (pos == std::string::npos || pos + 4 > limits_.max_head_bytes) {
        if (c.buf.size() < limits_.max_head_bytes) return;  // wait for more
        ++too_large_;
        return drop(431, "Request Header Fields Too Large",
                    "request headers larger than " + std::to_string(limits_.max_head_bytes) + " bytes");
      }
      c.head_end = pos + 4;
      const HeadInfo head = ParseHead(c.buf, c.head_end);
      if (head.header_lines > limits_.max_headers) {
        ++too_large_;
        return drop(431, "Request Header Fields Too Large",
                    "more than " + std::to_string(limits_.max_headers) + " header lines");
      }
      c.want = c.head_end;
      if (head.wait_for_body && head.body_bytes <= limits_.max_body_bytes) {
        if (buffered_.load() + head.body_bytes > limits_.max_buffered_bytes) {
          ++full_;
          return drop(503, "Service Unavailable", "busy: too many request bodies being received, retry later");
        }
        buffered_ += head.body_bytes;
        c.reserved = head.body_bytes;
        c.want = c.head_end + head.body_bytes;
        c.deadline = After(limits_.body_timeout_s);
      }
    }
    if (c.buf.size() < c.want) return;
    ::epoll_ctl(epoll_, EPOLL_CTL_DEL, c.fd, nullptr);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ready_.push_back(std::move(c));
    }
    conns_.erase(it);
    ready_cv_.notify_one();
  }

  // httplib's Stream over a connection whose request (head, and a declared body) is
  // in memory; anything further is read from the socket under the per-read timeout
  // and the request's total deadline.
  class ConnStream : public httplib::Stream {
   public:
    ConnStream(Conn& c, const HttpLimits& limits)
        : c_(c),
          read_timeout_s_(limits.read_timeout_s),
          write_timeout_s_(limits.body_timeout_s),
          deadline_(After(limits.body_timeout_s)) {}
    bool is_readable() const override { return off_ < c_.buf.size() || Wait(POLLIN); }
    bool is_writable() const override { return Wait(POLLOUT); }
    ssize_t read(char* ptr, size_t size) override {
      if (off_ < c_.buf.size()) {
        const std::size_t k = std::min(size, c_.buf.size() - off_);
        std::memcpy(ptr, c_.buf.data() + off_, k);
        off_ += k;
        return static_cast<ssize_t>(k);
      }
      if (!Wait(POLLIN)) return -1;
      ssize_t n;
      do n = ::recv(c_.fd, ptr, size, 0);
      while (n < 0 && errno == EINTR);
      return n;
    }
    ssize_t write(const char* ptr, size_t size) override {
      if (!writing_) {  // the answer's own deadline starts with its first byte
        writing_ = true;
        deadline_ = After(write_timeout_s_);
      }
      if (!Wait(POLLOUT)) return -1;
      ssize_t n;
      do n = ::send(c_.fd, ptr, size, MSG_NOSIGNAL);
      while (n < 0 && errno == EINTR);
      return n;
    }
    void get_remote_ip_and_port(std::string& ip, int& port) const override { Address(true, ip, port); }
    void get_local_ip_and_port(std::string& ip, int& port) const override { Address(false, ip, port); }
    socket_t socket() const override { return c_.fd; }
    // Drops what httplib consumed; the rest (a pipelined request) stays in the buffer.
    void Consume() {
      c_.buf.erase(0, off_);
      off_ = 0;
    }

   private:
    bool Wait(short events) const {
      const double left = std::chrono::duration<double>(deadline_ - Clock::now()).count();
      const double wait_s = std::min(read_timeout_s_, left);
      if (wait_s <= 0) return false;
      pollfd p{c_.fd, events, 0};
      int r;
      do r = ::poll(&p, 1, std::max(1, static_cast<int>(wait_s * 1000)));
      while (r < 0 && errno == EINTR);
      return r > 0;
    }
    void Address(bool remote, std::string& ip, int& port) const {
      sockaddr_storage addr{};
      socklen_t len = sizeof(addr);
      ip.clear();
      port = 0;
      const int r = remote ? ::getpeername(c_.fd, reinterpret_cast<sockaddr*>(&addr), &len)
                           : ::getsockname(c_.fd, reinterpret_cast<sockaddr*>(&addr), &len);
      if (r != 0) return;
      char text[INET6_ADDRSTRLEN] = {};
      if (addr.ss_family == AF_INET) {
        const auto* a = reinterpret_cast<const sockaddr_in*>(&addr);
        ::inet_ntop(AF_INET, &a->sin_addr, text, sizeof(text));
        port = ntohs(a->sin_port);
      } else if (addr.ss_family == AF_INET6) {
        const auto* a = reinterpret_cast<const sockaddr_in6*>(&addr);
        ::inet_ntop(AF_INET6, &a->sin6_addr, text, sizeof(text));
        port = ntohs(a->sin6_port);
      }
      ip = text;
    }
    Conn& c_;
    std::size_t off_ = 0;
    double read_timeout_s_;
    double write_timeout_s_;
    bool writing_ = false;
    Clock::time_point deadline_;
  };

  void WorkLoop() {
    for (;;) {
      Conn c;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        ready_cv_.wait(lock, [&] { return stopping_ || !ready_.empty(); });
        if (ready_.empty()) return;  // stopping, nothing left
        c = std::move(ready_.front());
        ready_.pop_front();
      }
      Serve(c);
    }
  }

  void Serve(Conn& c) {
    SetNonBlocking(c.fd, false);
    bool stopping;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stopping = stopping_;
    }
    const bool close_connection = stopping || c.served + 1 >= limits_.keep_alive_max_count;
    bool connection_closed = false;
    t_answer_status = 0;
    bool ok = false;
    {
      ConnStream stream(c, limits_);
      try {
        ok = owner_->process_request(stream, close_connection, connection_closed, nullptr);
      } catch (...) {
        ok = false;
      }
      stream.Consume();
    }
    Unreserve(c);
    ++c.served;
    // After an error answer the request's body may be unread: the connection closes.
    if (!ok || connection_closed || close_connection || t_answer_status <= 0 || t_answer_status >= 400) {
      Close(c);
      return;
    }
    c.head_end = 0;
    c.want = 0;
    c.idle = c.buf.empty();
    c.deadline = After(c.idle ? limits_.keep_alive_timeout_s : limits_.head_timeout_s);
    Hand(std::move(c));
  }

  HttpServer* owner_;
  const HttpLimits limits_;

  std::mutex mutex_;  // started_, stopping_, incoming_, ready_
  bool started_ = false;
  bool stopping_ = false;
  std::deque<Conn> incoming_;
  std::deque<Conn> ready_;
  std::condition_variable ready_cv_;

  int epoll_ = -1, wake_ = -1;
  std::thread reader_;
  std::vector<std::thread> workers_;
  std::unordered_map<int, Conn> conns_;  // the reader's only

  std::atomic<long long> open_{0}, too_large_{0}, timed_out_{0}, full_{0};
  std::atomic<std::size_t> buffered_{0};
};

namespace {

// httplib's accept loop enqueues process_and_close_socket for each connection: run it
// inline (it only hands the socket to the reader). Its shutdown, when the accept loop
// ends (stop()), stops the front.
class InlineQueue : public httplib::TaskQueue {
 public:
  explicit InlineQueue(std::function<void()> on_shutdown) : on_shutdown_(std::move(on_shutdown)) {}
  void enqueue(std::function<void()> fn) override { fn(); }
  void shutdown() override { on_shutdown_(); }

 private:
  std::function<void()> on_shutdown_;
};

}  // namespace

HttpServer::HttpServer() {
  SetLimits(HttpLimits{});
  new_task_queue = [this] {
    front_->Start();
    return new InlineQueue([this] { front_->Shutdown(); });
  };
  set_logger([](const httplib::Request&, const httplib::Response& res) { t_answer_status = res.status; });
}

HttpServer::~HttpServer() {
  if (front_) front_->Shutdown();
  // Bound but never run: httplib's stop() only closes a running server's socket.
  const socket_t sock = svr_sock_.exchange(INVALID_SOCKET);
  if (sock != INVALID_SOCKET) ::close(sock);
}

void HttpServer::SetLimits(const HttpLimits& limits) {
  if (front_) front_->Shutdown();
  limits_ = limits;
  limits_.workers = std::max(1, limits_.workers);
  front_ = std::make_unique<Front>(this, limits_);
  set_keep_alive_max_count(static_cast<std::size_t>(std::max(1, limits_.keep_alive_max_count)));
  set_keep_alive_timeout(static_cast<time_t>(std::max(1.0, limits_.keep_alive_timeout_s)));
  set_payload_max_length(limits_.max_body_bytes);
  const auto sec = static_cast<time_t>(limits_.read_timeout_s);
  set_read_timeout(sec, static_cast<time_t>((limits_.read_timeout_s - sec) * 1e6));
  set_write_timeout(sec, static_cast<time_t>((limits_.read_timeout_s - sec) * 1e6));
}

bool HttpServer::SetListenBacklog(int backlog) {
  return svr_sock_ != INVALID_SOCKET && ::listen(svr_sock_, backlog) == 0;
}

HttpServer::Counters HttpServer::counters() const { return front_ ? front_->counters() : Counters{}; }

namespace {

class MemoryStream : public httplib::Stream {
 public:
  explicit MemoryStream(const std::string& in) : in_(in) {}
  bool is_readable() const override { return off_ < in_.size(); }
  bool is_writable() const override { return true; }
  ssize_t read(char* ptr, size_t size) override {
    const std::size_t k = std::min(size, in_.size() - off_);
    std::memcpy(ptr, in_.data() + off_, k);
    off_ += k;
    return static_cast<ssize_t>(k);
  }
  ssize_t write(const char* ptr, size_t size) override {
    out.append(ptr, size);
    return static_cast<ssize_t>(size);
  }
  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    ip = "127.0.0.1";
    port = 1;
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    ip = "127.0.0.1";
    port = 2;
  }
  socket_t socket() const override { return INVALID_SOCKET; }
  std::string out;

 private:
  const std::string& in_;
  std::size_t off_ = 0;
};

}  // namespace

std::string HttpServer::AnswerInMemory(const std::string& request) {
  const std::size_t pos = request.substr(0, limits_.max_head_bytes).find("\r\n\r\n");
  if (pos == std::string::npos || pos + 4 > limits_.max_head_bytes) {
    if (request.size() < limits_.max_head_bytes) return "";
    return RefusalText(431, "Request Header Fields Too Large", "request headers too large");
  }
  if (ParseHead(request, pos + 4).header_lines > limits_.max_headers)
    return RefusalText(431, "Request Header Fields Too Large", "too many header lines");
  MemoryStream stream(request);
  bool connection_closed = false;
  process_request(stream, true, connection_closed, nullptr);
  return stream.out;
}

bool HttpServer::process_and_close_socket(socket_t sock) {
  front_->Accept(sock);
  return true;
}

}  // namespace dnd
