#include "tools/serve_cli.h"

#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "core/error.h"

namespace dnd {

namespace {
// Before the unit is applied: "-5" would otherwise wrap around in the unsigned option.
const CLI::Validator NotNegative(
    [](std::string& value) { return value.find('-') == std::string::npos ? "" : "must not be negative"; }, "", "");
}  // namespace

void AddServerLimitFlags(CLI::App* command, QueryServerOptions* o) {
  const CLI::AsSizeValue bytes(false);  // 64KB = 65536
  command->add_option("--queue", o->queue, "Queries that may wait for a thread; more get 503")->capture_default_str();
  command
      ->add_option("--max-body-bytes", o->max_body_bytes,
                   "Largest request body (by Content-Length; larger: 413), at most 256MB")
      ->check(NotNegative)
      ->transform(bytes)
      ->capture_default_str();
  command
      ->add_option("--max-image-pixels", o->max_image_pixels,
                   "Largest image (width x height, read from the PNG/JPEG header before decoding; larger: 400)")
      ->capture_default_str();
  command
      ->add_option("--max-header-bytes", o->max_header_bytes,
                   "Largest request head (request line + headers; larger: 431)")
      ->check(NotNegative)
      ->transform(bytes)
      ->capture_default_str();
  command->add_option("--max-headers", o->max_headers, "Most header lines in a request (more: 431)")
      ->capture_default_str();
  command
      ->add_option("--header-timeout", o->header_timeout_s,
                   "Seconds from a request's first byte to the end of its headers (later: 408, closed)")
      ->capture_default_str();
  command
      ->add_option("--body-timeout", o->body_timeout_s,
                   "Seconds to receive a declared body (later: 408, closed); also the most an answer's write takes")
      ->capture_default_str();
  command
      ->add_option("--max-connections", o->max_connections,
                   "Connections open at once (more: 503, closed); capped by the open-file limit")
      ->capture_default_str();
}

void CheckServerOptionsAsFlags(const QueryServerOptions& o) {
  std::string why;
  if (o.Check(&why)) return;
  auto text = [](auto v) {
    std::ostringstream s;
    s << v;
    return s.str();
  };
  // Check's messages start with the option's name; the table gives its flag and value.
  const std::vector<std::tuple<std::string, std::string, std::string>> names = {
      {"port", "--port", text(o.port)},
      {"threads", "--threads", text(o.threads)},
      {"queue", "--queue", text(o.queue)},
      {"max_body_bytes", "--max-body-bytes", text(o.max_body_bytes)},
      {"max_image_pixels", "--max-image-pixels", text(o.max_image_pixels)},
      {"max_header_bytes", "--max-header-bytes", text(o.max_header_bytes)},
      {"max_headers", "--max-headers", text(o.max_headers)},
      {"header_timeout_s", "--header-timeout", text(o.header_timeout_s)},
      {"body_timeout_s", "--body-timeout", text(o.body_timeout_s)},
      {"max_connections", "--max-connections", text(o.max_connections)}};
  for (const auto& [name, flag, value] : names)
    if (why.rfind(name + " ", 0) == 0) throw InputError("serve: " + flag + why.substr(name.size()) + " (got " + value + ")");
  throw InputError("serve: " + why);
}

}  // namespace dnd
