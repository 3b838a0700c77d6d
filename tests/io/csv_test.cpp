#include "io/csv.hpp"

#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <stdexcept>

#include "core/types.hpp"
#include "io/atomic_file.hpp"
#include "temp_dir.hpp"

namespace flexdem {
namespace {

TEST(Csv, NumbersRoundTripThroughAFile) {
  test::TempDir dir;
  CsvTable table({"a", "b", "c"});
  table.add_row({1e-300, -0.0, 123456.789});
  const std::array<double, 3> second{-2.5, 1e300, 0.1};
  table.add_row(second);
  table.write(dir / "t.csv");
  EXPECT_EQ(table.rows(), 2u);

  const CsvData data = read_csv(dir / "t.csv");
  ASSERT_EQ(data.header, (std::vector<std::string>{"a", "b", "c"}));
  ASSERT_EQ(data.rows.size(), 2u);
  EXPECT_EQ(data.number(0, 0), 1e-300);
  EXPECT_EQ(data.number(0, 1), 0.0);
  EXPECT_TRUE(std::signbit(data.number(0, 1)));
  EXPECT_EQ(data.number(0, 2), 123456.789);
  EXPECT_EQ(data.numbers("b"), (std::vector<double>{-0.0, 1e300}));
  EXPECT_EQ(data.numbers("c")[1], 0.1);
}

TEST(Csv, NumKeepsTenSignificantDigits) {
  EXPECT_EQ(CsvTable::num(1.0 / 3.0), "0.3333333333");
  EXPECT_EQ(CsvTable::num(-0.0), "-0");
  EXPECT_EQ(CsvTable::num(1e-300), "1e-300");
}

TEST(Csv, TextOfATableIsHeaderThenRows) {
  CsvTable table({"stage", "p"});
  table.add_row({"isotropic", CsvTable::num(100e3)});
  EXPECT_EQ(table.str(), "stage,p\nisotropic,100000\n");
}

TEST(Csv, RowsOfTheWrongLengthOrWithCommasAreRejected) {
  CsvTable table({"a", "b"});
  EXPECT_THROW(table.add_row({1.0}), std::invalid_argument);
  EXPECT_THROW(table.add_row({"x,y", "z"}), std::invalid_argument);
  EXPECT_THROW(CsvTable({"a", "a"}), std::invalid_argument);
  EXPECT_EQ(table.rows(), 0u);
}

TEST(Csv, AJoinedRowIsTheSameTextAsItsCellsAndIsCheckedAlike) {
  CsvTable cells({"step", "p", "side"}), joined({"step", "p", "side"});
  cells.add_row({"1000", CsvTable::num(1.0 / 3.0), "-1"});
  joined.add_joined_row("1000,0.3333333333,-1");
  EXPECT_EQ(joined.str(), cells.str());
  EXPECT_EQ(joined.rows(), 1u);
  EXPECT_THROW(joined.add_joined_row("1,2"), std::invalid_argument);        // a cell short
  EXPECT_THROW(joined.add_joined_row("1,2,3,4"), std::invalid_argument);    // one too many
  EXPECT_THROW(joined.add_joined_row("1,\"2\",3"), std::invalid_argument);  // a quote
  EXPECT_THROW(joined.add_joined_row("1,2\n3,4"), std::invalid_argument);   // a line break
  EXPECT_EQ(joined.rows(), 1u);
  EXPECT_EQ(joined.str(), cells.str());
}

TEST(Csv, AMissingColumnErrorNamesTheColumnAndTheFile) {
  test::TempDir dir;
  write_file_atomic(dir / "t.csv", "x,y\n1,2\n");
  const CsvData data = read_csv(dir / "t.csv");
  try {
    (void)data.column("pressure");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("'pressure'"), std::string::npos) << msg;
    EXPECT_NE(msg.find((dir / "t.csv").string()), std::string::npos) << msg;
  }
}

TEST(Csv, ReaderAcceptsCrlfCommentsBlankLinesAndNoFinalNewline) {
  test::TempDir dir;
  write_file_atomic(dir / "t.csv", "# written by hand\r\n x , y \r\n\r\n1,+2\r\n# a note\r\n3, 4e-3");
  const CsvData data = read_csv(dir / "t.csv");
  ASSERT_EQ(data.header, (std::vector<std::string>{"x", "y"}));
  ASSERT_EQ(data.rows.size(), 2u);
  EXPECT_EQ(data.numbers("y"), (std::vector<double>{2.0, 4e-3}));
  EXPECT_EQ(data.line, (std::vector<std::size_t>{4, 6}));
}

TEST(Csv, ANonNumberIsReportedWithItsLineAndColumn) {
  test::TempDir dir;
  write_file_atomic(dir / "t.csv", "x,y\n1,2\n3,abc\n");
  const CsvData data = read_csv(dir / "t.csv");
  try {
    (void)data.numbers("y");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("line 3"), std::string::npos) << msg;
    EXPECT_NE(msg.find("column 'y'"), std::string::npos) << msg;
    EXPECT_NE(msg.find("'abc'"), std::string::npos) << msg;
  }
}

TEST(Csv, ARowWithTheWrongCellCountIsAnInputError) {
  test::TempDir dir;
  write_file_atomic(dir / "t.csv", "x,y\n1,2\n3\n");
  EXPECT_THROW((void)read_csv(dir / "t.csv"), InputError);
  write_file_atomic(dir / "empty.csv", "# nothing\n\n");
  EXPECT_THROW((void)read_csv(dir / "empty.csv"), InputError);
}

}  // namespace
}  // namespace flexdem
