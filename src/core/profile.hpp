#pragma once
// Wall-clock time per stage of the step, accumulated over a run (Box2D style).
#include <array>
#include <chrono>
#include <cstddef>
#include <string_view>

namespace flexdem {

enum class Stage : std::size_t { Detect, Forces, Control, Integrate, Walls, Count };

inline constexpr std::array<std::string_view, static_cast<std::size_t>(Stage::Count)> kStageNames{
    "detect", "forces", "control", "integrate", "walls"};

class Profile {
 public:
  using Clock = std::chrono::steady_clock;
  void add(Stage s, Clock::duration d) { seconds_[static_cast<std::size_t>(s)] += std::chrono::duration<double>(d).count(); }
  double seconds(Stage s) const { return seconds_[static_cast<std::size_t>(s)]; }
  double total() const {
    double t = 0.0;
    for (double s : seconds_) t += s;
    return t;
  }
  void reset() { seconds_ = {}; }

 private:
  std::array<double, static_cast<std::size_t>(Stage::Count)> seconds_{};
};

/// Seconds from t0 to now.
inline double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// Adds the time until the end of scope to one stage.
class ScopedStage {
 public:
  ScopedStage(Profile& p, Stage s) : p_(p), s_(s), t0_(Profile::Clock::now()) {}
  ~ScopedStage() { p_.add(s_, Profile::Clock::now() - t0_); }
  ScopedStage(const ScopedStage&) = delete;
  ScopedStage& operator=(const ScopedStage&) = delete;

 private:
  Profile& p_;
  Stage s_;
  Profile::Clock::time_point t0_;
};

}  // namespace flexdem
