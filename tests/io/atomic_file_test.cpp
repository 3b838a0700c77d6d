#include "io/atomic_file.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "core/types.hpp"
#include "temp_dir.hpp"

namespace flexdem {
namespace {

namespace fs = std::filesystem;

TEST(AtomicFile, WriteReplacesTheContentAndLeavesNoTmpFile) {
  test::TempDir dir;
  const fs::path file = dir / "out.txt";
  write_file_atomic(file, "first version, longer than the second\n");
  write_file_atomic(file, "second\n");
  EXPECT_EQ(read_file(file), "second\n");
  EXPECT_FALSE(fs::exists(dir / "out.txt.tmp"));
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator{}), 1);
}

TEST(AtomicFile, PartsAreWrittenOneAfterTheOtherAsOneFile) {
  test::TempDir dir;
  const fs::path file = dir / "table.csv";
  write_file_atomic(file, "an older, longer version of the table\n");
  const std::string body(100000, 'x');
  const std::string_view parts[] = {"x,y\n", "", body, "\nend\n"};
  write_file_atomic(file, parts);
  EXPECT_EQ(read_file(file), "x,y\n" + body + "\nend\n");
  const std::string_view synced[] = {"a", "b"};
  write_file_atomic(dir / "synced.txt", synced, Durability::Fsync);
  EXPECT_EQ(read_file(dir / "synced.txt"), "ab");
  EXPECT_FALSE(fs::exists(dir / "table.csv.tmp"));
  EXPECT_FALSE(fs::exists(dir / "synced.txt.tmp"));
}

TEST(AtomicFile, WriteCreatesMissingParentFolders) {
  test::TempDir dir;
  const fs::path file = dir / "a/b/c.txt";
  write_file_atomic(file, std::string("x\0y", 3));
  EXPECT_EQ(read_file(file), std::string("x\0y", 3));
}

TEST(AtomicFile, WriteIntoAFileInsteadOfAFolderThrowsNamingThePath) {
  test::TempDir dir;
  write_file_atomic(dir / "plain", "not a folder");
  try {
    write_file_atomic(dir / "plain/inside.txt", "x");
    FAIL() << "expected std::runtime_error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("plain/inside.txt"), std::string::npos) << e.what();
  }
}

TEST(AtomicFile, ReadingAMissingFileIsAnInputErrorNamingIt) {
  test::TempDir dir;
  const fs::path file = dir / "missing.csv";
  try {
    (void)read_file(file);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), "cannot read file '" + file.string() + "': no such file");
  }
}

}  // namespace
}  // namespace flexdem
