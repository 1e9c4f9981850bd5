#pragma once
// Little-endian-as-stored byte payloads of the map bundle's binary stores
// (map_bundle.cc, dense_blocks.cc): a writer that appends trivially copyable
// values, and a reader that refuses to read past the end, naming the file.
#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>
#include <utility>

#include "core/error.h"

namespace dnd::internal {

class BundleWriter {
 public:
  template <typename T>
  void Put(const T& value) {
    static_assert(std::is_trivially_copyable<T>::value, "POD only");
    buffer_.append(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  void PutBytes(const void* data, size_t size) { buffer_.append(static_cast<const char*>(data), size); }
  void PutString(const std::string& s) {
    Put<uint32_t>(static_cast<uint32_t>(s.size()));
    buffer_.append(s);
  }
  const std::string& bytes() const { return buffer_; }

 private:
  std::string buffer_;
};

class BundleReader {
 public:
  BundleReader(const std::string& bytes, std::string file) : bytes_(bytes), file_(std::move(file)) {}
  template <typename T>
  T Get() {
    T value;
    Need(sizeof(T));
    std::memcpy(&value, bytes_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return value;
  }
  void GetBytes(void* out, size_t size) {
    Need(size);
    std::memcpy(out, bytes_.data() + pos_, size);
    pos_ += size;
  }
  std::string GetString() {
    const uint32_t size = Get<uint32_t>();
    Need(size);
    std::string s = bytes_.substr(pos_, size);
    pos_ += size;
    return s;
  }
  size_t remaining() const { return bytes_.size() - pos_; }
  bool AtEnd() const { return pos_ == bytes_.size(); }
  [[noreturn]] void Fail(const std::string& why) const {
    throw InputError(file_, 0, "damaged map bundle file: " + why);
  }

 private:
  void Need(size_t size) const {
    if (size > bytes_.size() - pos_) Fail("truncated");
  }
  const std::string& bytes_;
  std::string file_;
  size_t pos_ = 0;
};

}  // namespace dnd::internal
