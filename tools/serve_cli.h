#pragma once
// The flags of `dnd serve` that set the server's limits (QueryServerOptions: body,
// decoded pixels, request head, timeouts, queue, connections), with the options'
// own defaults, and their check, whose message names the flag.
#include <CLI/CLI.hpp>

#include "tools/query_server.h"

namespace dnd {

// Adds --queue, --max-body-bytes, --max-image-pixels, --max-header-bytes, --max-headers,
// --header-timeout, --body-timeout and --max-connections to `command`, bound to
// `options` (whose current values are the defaults shown by --help). Byte counts take
// a unit too (64KB, 32MB; KB = 1024 bytes).
void AddServerLimitFlags(CLI::App* command, QueryServerOptions* options);
// QueryServerOptions::Check, with the failing option named by its flag and the value
// given ("--max-headers must be positive (got 0)"); throws InputError.
void CheckServerOptionsAsFlags(const QueryServerOptions& options);

}  // namespace dnd
