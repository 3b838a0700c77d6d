#pragma once
// A binary archive for checkpoints: one class that either writes or reads, so
// that every component lists its state once (`a.pod(x); a.vec(v); ...`) and
// saving and loading cannot drift apart.
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <type_traits>
#include <vector>

#include "core/types.hpp"

namespace flexdem {

class Archive {
 public:
  enum class Mode { Save, Load };

  static Archive saver() { return Archive(Mode::Save, {}); }
  static Archive loader(std::string bytes) { return Archive(Mode::Load, std::move(bytes)); }

  bool loading() const { return mode_ == Mode::Load; }
  const std::string& bytes() const { return buf_; }

  template <class T>
  void pod(T& x) {
    static_assert(std::is_trivially_copyable_v<T>);
    if (mode_ == Mode::Save) {
      buf_.append(reinterpret_cast<const char*>(&x), sizeof(T));
    } else {
      need(sizeof(T));
      std::memcpy(&x, buf_.data() + pos_, sizeof(T));
      pos_ += sizeof(T);
    }
  }
  template <class T, class A>
  void vec(std::vector<T, A>& v) {
    std::uint64_t n = v.size();
    pod(n);
    if (mode_ == Mode::Load) {
      // Each element takes at least this many bytes (a string: its length), so a corrupt count
      // cannot ask for more elements than the rest of the buffer holds.
      constexpr std::size_t least = std::is_same_v<T, std::string> ? sizeof(std::uint64_t)
                                    : std::is_same_v<T, bool>      ? sizeof(bool)
                                                                   : sizeof(T);
      if (n > (buf_.size() - pos_) / least) throw InputError("checkpoint is truncated");
      v.resize(n);
    }
    if constexpr (std::is_same_v<T, bool>) {
      for (std::uint64_t i = 0; i < n; ++i) {
        bool b = v[i];
        pod(b);
        v[i] = b;
      }
    } else if constexpr (std::is_same_v<T, std::string>) {
      for (auto& s : v) str(s);
    } else {
      static_assert(std::is_trivially_copyable_v<T>);
      if (mode_ == Mode::Save) {
        if (n > 0) buf_.append(reinterpret_cast<const char*>(v.data()), n * sizeof(T));
      } else {
        need(n * sizeof(T));
        if (n > 0) std::memcpy(v.data(), buf_.data() + pos_, n * sizeof(T));  // data() may be null when empty
        pos_ += n * sizeof(T);
      }
    }
  }
  void str(std::string& s) {
    std::uint64_t n = s.size();
    pod(n);
    if (mode_ == Mode::Save) {
      buf_ += s;
    } else {
      need(n);
      s.assign(buf_.data() + pos_, n);
      pos_ += n;
    }
  }
  /// A tag that must match on load: catches a checkpoint of another layout.
  void tag(const char* name) {
    std::string t = name;
    std::string got = t;
    str(got);
    if (mode_ == Mode::Load && got != t)
      throw InputError("checkpoint does not match this build (expected section '" + t + "', found '" + got + "')");
  }

 private:
  Archive(Mode m, std::string bytes) : mode_(m), buf_(std::move(bytes)) {}
  void need(std::size_t n) const {
    if (pos_ + n > buf_.size()) throw InputError("checkpoint is truncated");
  }
  Mode mode_;
  std::string buf_;
  std::size_t pos_ = 0;
};

}  // namespace flexdem
