// Checkpoint files: framed, checked, two generations.
#include "io/checkpoint_file.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "core/types.hpp"
#include "io/atomic_file.hpp"
#include "temp_dir.hpp"

namespace flexdem {
namespace {

namespace fs = std::filesystem;

std::string why_rejected(const std::string& bytes) {
  try {
    (void)unframe_checkpoint(bytes);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(CheckpointFile, AFramedPayloadReadsBackUnchanged) {
  const std::string payload("state\0with zero bytes", 21);
  EXPECT_EQ(unframe_checkpoint(frame_checkpoint(payload)), payload);
  EXPECT_EQ(unframe_checkpoint(frame_checkpoint("")), "");
}

TEST(CheckpointFile, TruncationCorruptionAndForeignFilesAreEachNamed) {
  const std::string good = frame_checkpoint(std::string(1000, 'x'));
  EXPECT_NE(why_rejected(good.substr(0, good.size() - 1)).find("truncated"), std::string::npos);
  EXPECT_NE(why_rejected(good.substr(0, 10)).find("truncated"), std::string::npos);
  std::string flipped = good;
  flipped[500] ^= 0x01;
  EXPECT_NE(why_rejected(flipped).find("checksum mismatch"), std::string::npos);
  EXPECT_NE(why_rejected("PK\3\4 a zip file, not a checkpoint").find("not a flexdem checkpoint"), std::string::npos);
  std::string other_version = good;
  other_version[8] = 99;
  EXPECT_NE(why_rejected(other_version).find("format version 99"), std::string::npos);
}

TEST(CheckpointFile, TheNewestTwoGenerationsAreKept) {
  test::TempDir dir;
  write_checkpoint(dir.path(), "one");
  write_checkpoint(dir.path(), "two");
  write_checkpoint(dir.path(), "three");
  EXPECT_EQ(unframe_checkpoint(read_file(latest_checkpoint(dir.path()))), "three");
  EXPECT_EQ(unframe_checkpoint(read_file(previous_checkpoint(dir.path()))), "two");
  const auto c = read_checkpoint(dir.path());
  ASSERT_TRUE(c);
  EXPECT_EQ(c->payload, "three");
  EXPECT_TRUE(c->rejected.empty());
  EXPECT_FALSE(fs::exists(dir / "checkpoint.bin.tmp"));
}

TEST(CheckpointFile, ACorruptLatestFallsBackToThePreviousAndSaysWhy) {
  test::TempDir dir;
  write_checkpoint(dir.path(), "older state");
  write_checkpoint(dir.path(), "newer state");
  const std::string bytes = read_file(latest_checkpoint(dir.path()));
  write_file_atomic(latest_checkpoint(dir.path()), bytes.substr(0, bytes.size() / 2));  // a torn write
  const auto c = read_checkpoint(dir.path());
  ASSERT_TRUE(c);
  EXPECT_EQ(c->payload, "older state");
  EXPECT_EQ(c->file, previous_checkpoint(dir.path()));
  ASSERT_EQ(c->rejected.size(), 1u);
  EXPECT_NE(c->rejected[0].find("checkpoint.bin: truncated"), std::string::npos) << c->rejected[0];
}

TEST(CheckpointFile, NoCheckpointIsNulloptAndOnlyBadOnesAreAnError) {
  test::TempDir dir;
  EXPECT_FALSE(read_checkpoint(dir.path()));
  write_file_atomic(latest_checkpoint(dir.path()), "garbage");
  EXPECT_THROW(read_checkpoint(dir.path()), InputError);
  remove_checkpoints(dir.path());
  EXPECT_FALSE(has_checkpoint(dir.path()));
}

TEST(CheckpointFile, DurableWritesLeaveNoTemporaryFile) {
  test::TempDir dir;
  write_file_atomic(dir / "a.bin", "x", Durability::Fsync);
  EXPECT_EQ(read_file(dir / "a.bin"), "x");
  EXPECT_FALSE(fs::exists(dir / "a.bin.tmp"));
}

}  // namespace
}  // namespace flexdem
