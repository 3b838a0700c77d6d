#pragma once
// Plain comma-separated tables: time series, packings, anything a spreadsheet
// or pandas should open without options.
//
// Deliberately minimal: no quoting, so a cell may not contain ',', '"' or a
// line break (add_row rejects those). The reader skips blank lines and lines
// starting with '#', accepts CRLF and a missing final newline, and trims
// spaces around cells.
#include <cstddef>
#include <filesystem>
#include <initializer_list>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace flexdem {

class CsvTable {
 public:
  /// Throws std::invalid_argument on an empty, duplicate or unwritable column name.
  explicit CsvTable(std::vector<std::string> columns);

  /// One row; the cell count must equal the column count (std::invalid_argument).
  void add_row(std::vector<std::string> cells);
  void add_row(std::span<const double> values);
  void add_row(std::initializer_list<double> values) { add_row(std::span<const double>(values.begin(), values.size())); }

  /// One row already joined: cells separated by ',' (as many as the columns), none with '"' or
  /// a line break (std::invalid_argument). What a caller that formats its cells into one
  /// buffer adds without a string per cell.
  void add_joined_row(std::string_view line);

  /// A number as a cell: 10 significant digits ("{:.10g}"), enough for plots and fits.
  static std::string num(double v);

  const std::vector<std::string>& columns() const { return columns_; }
  std::size_t rows() const { return rows_; }
  /// Header and rows, '\n' after every line.
  std::string str() const;
  /// Atomic (see write_file_atomic).
  void write(const std::filesystem::path& path) const;

 private:
  std::vector<std::string> columns_;
  // The rows as written, '\n' after each (kept joined: a write copies them, and a large table
  // is not a string per cell).
  std::string body_;
  std::size_t rows_ = 0;
};

/// A CSV file as read: header, rows of (trimmed) cells, and where each row came from.
struct CsvData {
  std::filesystem::path file;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::vector<std::size_t> line;  // 1-based line number of each row in the file

  bool has_column(std::string_view name) const;
  /// Index of a column; InputError naming the column and the file if absent.
  std::size_t column(std::string_view name) const;
  /// Cell as a number; InputError with file, line and column if it is not one.
  double number(std::size_t row, std::size_t col) const;
  /// A whole column as numbers.
  std::vector<double> numbers(std::string_view name) const;
  /// "'file' line N" for messages about a row.
  std::string where(std::size_t row) const;
};

/// InputError if the file is missing, has no header, or a row has the wrong cell count.
CsvData read_csv(const std::filesystem::path& path);

/// Parses a whole string as a double (no surrounding text); false if it is not one.
bool parse_double(std::string_view text, double& out);

}  // namespace flexdem
