// The server's entry (its own library: it needs the whole query service).
#include <memory>
#include <string>

#include "core/error.h"
#include "fuzz/fuzz_entries.h"
#include "tests/tools/fake_query_pipeline.h"
#include "tools/query_server.h"

namespace dnd::fuzz {

void QueryRequest(const uint8_t* data, std::size_t size) {
  static QueryServer* server = [] {
    QueryServerOptions options;
    options.host = "127.0.0.1";
    options.port = 0;
    options.threads = 1;
    options.queue = 2;
    return new QueryServer(std::make_shared<test::RegisteringFakePipeline>(), options);  // lives for the process
  }();
  const std::string answer = server->AnswerInMemory(std::string(reinterpret_cast<const char*>(data), size));
  if (answer.rfind("HTTP/1.1 5", 0) == 0 && answer.rfind("HTTP/1.1 503", 0) != 0)
    throw InternalError("server answered " + answer.substr(0, 200));
}

}  // namespace dnd::fuzz
