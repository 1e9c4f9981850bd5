#pragma once
// The HTTP side of the service tests and of the query bench: cpp-httplib included
// the way tools/query_server.cc includes it, and the options of a server on a free
// loopback port. Include this header last: OpenSSL's headers (pulled in by httplib)
// define macros that break Eigen's.
#include "datasets/kapture.h"
#include "tools/query_server.h"

// Debian's libcpp-httplib.so is built with these features; the header's class
// layouts depend on them, so they must match the library (and tools/query_server.cc).
#define CPPHTTPLIB_OPENSSL_SUPPORT
#define CPPHTTPLIB_ZLIB_SUPPORT
#define CPPHTTPLIB_BROTLI_SUPPORT
#include <httplib.h>

namespace dnd::test {

// Host 127.0.0.1, port 0 (any free one: QueryServer::Bind returns it); with `query`,
// the server also knows the cameras of its sensors.txt.
inline QueryServerOptions LoopbackServerOptions(const Kapture* query = nullptr) {
  QueryServerOptions options;
  options.host = "127.0.0.1";
  options.port = 0;
  if (query)
    for (const auto& [id, sensor] : query->sensors)
      if (sensor.type == "camera") options.extra_cameras[id] = sensor.camera;
  return options;
}

}  // namespace dnd::test
