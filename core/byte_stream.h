#pragma once
// Little-endian-as-stored binary payloads (the map bundle's stores, the retrieval
// index): a writer that appends trivially copyable values, and a reader that
// refuses to read past the end, naming the file and what it holds.
#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>
#include <utility>

#include "core/error.h"

namespace dnd {

class ByteWriter {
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

// Reads from bytes it does not own (they must outlive it). Every failure throws
// InputError(file, 0, damaged_prefix + why); a read past the end says "truncated".
class ByteReader {
 public:
  ByteReader(const void* data, size_t size, std::string file, std::string damaged_prefix)
      : data_(static_cast<const char*>(data)), size_(size), file_(std::move(file)), prefix_(std::move(damaged_prefix)) {}
  template <typename T>
  T Get() {
    static_assert(std::is_trivially_copyable<T>::value, "POD only");
    T value;
    GetBytes(&value, sizeof(T));
    return value;
  }
  void GetBytes(void* out, size_t size) {
    Need(size);
    std::memcpy(out, data_ + pos_, size);
    pos_ += size;
  }
  std::string GetString() {
    const uint32_t size = Get<uint32_t>();
    Need(size);
    std::string s(data_ + pos_, size);
    pos_ += size;
    return s;
  }
  size_t remaining() const { return size_ - pos_; }
  bool AtEnd() const { return pos_ == size_; }
  [[noreturn]] void Fail(const std::string& why) const { throw InputError(file_, 0, prefix_ + why); }

 private:
  void Need(size_t size) const {
    if (size > size_ - pos_) Fail("truncated");
  }
  const char* data_;
  size_t size_;
  std::string file_, prefix_;
  size_t pos_ = 0;
};

}  // namespace dnd
