#include "io/csv.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <stdexcept>
#include <system_error>

#include "core/types.hpp"
#include "io/atomic_file.hpp"

namespace flexdem {

namespace {

void check_cell(std::string_view cell) {
  if (cell.find_first_of(",\"\r\n") != std::string_view::npos)
    throw std::invalid_argument(fmt::format("CSV cell '{}' contains ',', '\"' or a line break", cell));
}

std::string_view trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

std::vector<std::string> split(std::string_view line) {
  std::vector<std::string> cells;
  std::size_t start = 0;
  while (true) {
    const auto comma = line.find(',', start);
    cells.emplace_back(trim(line.substr(start, comma - start)));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return cells;
}

std::string join(const std::vector<std::string>& cells) {
  std::string s;
  for (std::size_t i = 0; i < cells.size(); ++i) {
    if (i) s += ',';
    s += cells[i];
  }
  return s;
}

}  // namespace

bool parse_double(std::string_view text, double& out) {
  // from_chars rejects a leading '+', which hand-written files do contain.
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  if (text.empty()) return false;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), out);
  return ec == std::errc{} && end == text.data() + text.size();
}

CsvTable::CsvTable(std::vector<std::string> columns) : columns_(std::move(columns)) {
  for (std::size_t i = 0; i < columns_.size(); ++i) {
    if (columns_[i].empty()) throw std::invalid_argument(fmt::format("CSV column {} has an empty name", i));
    check_cell(columns_[i]);
    for (std::size_t j = 0; j < i; ++j)
      if (columns_[j] == columns_[i]) throw std::invalid_argument(fmt::format("CSV column '{}' appears twice", columns_[i]));
  }
}

void CsvTable::add_row(std::vector<std::string> cells) {
  if (cells.size() != columns_.size())
    throw std::invalid_argument(fmt::format("CSV row has {} cells, the table has {} columns ({})", cells.size(),
                                            columns_.size(), join(columns_)));
  for (std::size_t i = 0; i < cells.size(); ++i) {
    check_cell(cells[i]);
    if (i) body_ += ',';
    body_ += cells[i];
  }
  body_ += '\n';
  ++rows_;
}

void CsvTable::add_joined_row(std::string_view line) {
  if (line.find_first_of("\"\r\n") != std::string_view::npos)
    throw std::invalid_argument(fmt::format("CSV row '{}' contains '\"' or a line break", line));
  const std::size_t cells = static_cast<std::size_t>(std::count(line.begin(), line.end(), ',')) + 1;
  if (cells != columns_.size())
    throw std::invalid_argument(fmt::format("CSV row has {} cells, the table has {} columns ({})", cells,
                                            columns_.size(), join(columns_)));
  body_ += line;
  body_ += '\n';
  ++rows_;
}

void CsvTable::add_row(std::span<const double> values) {
  std::vector<std::string> cells;
  cells.reserve(values.size());
  for (double v : values) cells.push_back(num(v));
  add_row(std::move(cells));
}

std::string CsvTable::num(double v) { return fmt::format("{:.10g}", v); }

std::string CsvTable::str() const { return join(columns_) + '\n' + body_; }

void CsvTable::write(const std::filesystem::path& path) const {
  const std::string header = join(columns_) + '\n';
  const std::string_view parts[] = {header, body_};  // (the body not copied into one string first)
  write_file_atomic(path, parts);
}

bool CsvData::has_column(std::string_view name) const {
  return std::find(header.begin(), header.end(), name) != header.end();
}

std::size_t CsvData::column(std::string_view name) const {
  const auto it = std::find(header.begin(), header.end(), name);
  if (it == header.end())
    throw InputError(fmt::format("file '{}' has no column '{}' (columns: {})", file.string(), name, join(header)));
  return static_cast<std::size_t>(it - header.begin());
}

std::string CsvData::where(std::size_t row) const { return fmt::format("'{}' line {}", file.string(), line.at(row)); }

double CsvData::number(std::size_t row, std::size_t col) const {
  const std::string& cell = rows.at(row).at(col);
  double v = 0.0;
  if (!parse_double(cell, v))
    throw InputError(fmt::format("{}, column '{}': '{}' is not a number", where(row), header.at(col), cell));
  return v;
}

std::vector<double> CsvData::numbers(std::string_view name) const {
  const std::size_t col = column(name);
  std::vector<double> out(rows.size());
  for (std::size_t r = 0; r < rows.size(); ++r) out[r] = number(r, col);
  return out;
}

CsvData read_csv(const std::filesystem::path& path) {
  const std::string text = read_file(path);
  CsvData data;
  data.file = path;
  std::string_view rest = text;
  // A UTF-8 byte order mark (spreadsheet exports) would otherwise stick to the first column name.
  if (rest.substr(0, 3) == "\xEF\xBB\xBF") rest.remove_prefix(3);
  bool have_header = false;
  for (std::size_t lineno = 1; !rest.empty(); ++lineno) {
    const auto nl = rest.find('\n');
    std::string_view line = rest.substr(0, nl);
    rest = nl == std::string_view::npos ? std::string_view{} : rest.substr(nl + 1);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    const std::string_view content = trim(line);
    if (content.empty() || content.front() == '#') continue;
    auto cells = split(content);
    if (!have_header) {
      for (std::size_t i = 0; i < cells.size(); ++i)
        for (std::size_t j = 0; j < i; ++j)
          if (!cells[i].empty() && cells[i] == cells[j])
            throw InputError(fmt::format("'{}' line {}: column '{}' appears twice", path.string(), lineno, cells[i]));
      data.header = std::move(cells);
      have_header = true;
      continue;
    }
    if (cells.size() != data.header.size())
      throw InputError(fmt::format("'{}' line {}: {} cells, the header has {} ({})", path.string(), lineno,
                                   cells.size(), data.header.size(), join(data.header)));
    data.rows.push_back(std::move(cells));
    data.line.push_back(lineno);
  }
  if (!have_header) throw InputError(fmt::format("file '{}' is empty: expected a header line", path.string()));
  return data;
}

}  // namespace flexdem
