#include "core/config.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>

namespace sd {

namespace {

std::string trim(std::string s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  const auto e = s.find_last_not_of(" \t\r\n");
  return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
}

bool parseDouble(const std::string& text, double& out) {
  const std::string t = trim(text);
  if (t.empty()) return false;
  char* end = nullptr;
  errno = 0;
  out = std::strtod(t.c_str(), &end);
  return errno == 0 && end && *end == '\0';
}

bool parseInt(const std::string& text, int& out) {
  const std::string t = trim(text);
  if (t.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const long v = std::strtol(t.c_str(), &end, 10);
  if (errno != 0 || !end || *end != '\0' || v < INT32_MIN || v > INT32_MAX) return false;
  out = static_cast<int>(v);
  return true;
}

// cv::FileStorage keeps "word   # comment" as one string: drop a comment that follows white space.
std::string stripInlineComment(const std::string& text) {
  for (size_t i = 1; i < text.size(); ++i)
    if (text[i] == '#' && (text[i - 1] == ' ' || text[i - 1] == '\t')) return trim(text.substr(0, i));
  return trim(text);
}

std::vector<std::string> splitList(std::string t) {
  t = trim(t);
  if (!t.empty() && t.front() == '[' && t.back() == ']') t = t.substr(1, t.size() - 2);
  std::vector<std::string> parts;
  std::stringstream ss(t);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (!trim(item).empty()) parts.push_back(trim(item));
  }
  return parts;
}

}  // namespace

ConfigReader::ConfigReader(const std::string& path) : file_(path) {
  if (path.empty()) return;
  try {
    fs_.open(path, cv::FileStorage::READ);
  } catch (const cv::Exception& e) {
    // OpenCV asserts on "buf" when the text is empty or starts with a NUL byte.
    const std::string why = trim(e.err) == "buf" ? "empty, or binary data" : trim(e.err);
    throw ConfigError(path + ": cannot parse YAML: " + why);
  }
  if (!fs_.isOpened()) throw ConfigError(path + ": cannot open config file");
  if (!fs_.root().isMap() && !fs_.root().empty())
    throw ConfigError(path + ": top level must be a map of sections");
  // Empty or unusable input is an error, never an empty success: a file that parses to nothing (a header,
  // comments, garbage after a comment sign) would otherwise run on the defaults without a word.
  if (fs_.root().empty() || fs_.root().size() == 0)
    throw ConfigError(path + ": no sections (an empty config file; leave out --config for the defaults)");
}

ConfigReader ConfigReader::fromText(const std::string& yaml, const std::string& name) {
  ConfigReader r;
  r.file_ = name;
  try {
    r.fs_.open(yaml, cv::FileStorage::READ | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_YAML);
  } catch (const cv::Exception& e) {
    throw ConfigError(name + ": cannot parse YAML: " + trim(e.err));
  }
  return r;
}

void ConfigReader::addOverride(const std::string& assignment) {
  const auto eq = assignment.find('=');
  const auto dot = assignment.find('.');
  if (eq == std::string::npos || dot == std::string::npos || dot > eq)
    throw ConfigError("override '" + assignment + "' must look like section.key=value");
  overrides_[trim(assignment.substr(0, eq))] = trim(assignment.substr(eq + 1));
}

cv::FileNode ConfigReader::node(const std::string& section, const std::string& key) const {
  if (!fs_.isOpened()) return {};
  cv::FileNode s = fs_[section];
  if (s.empty() || !s.isMap()) return {};
  return s[key];
}

const std::string* ConfigReader::override(const std::string& section, const std::string& key) {
  const std::string full = section + "." + key;
  auto it = overrides_.find(full);
  if (it == overrides_.end()) return nullptr;
  used_overrides_.insert(full);
  return &it->second;
}

void ConfigReader::finishSection(const std::string& name, const std::set<std::string>& known) {
  sections_read_.insert(name);
  if (!fs_.isOpened()) return;
  cv::FileNode s = fs_[name];
  if (s.empty()) return;
  if (!s.isMap()) throw ConfigError(where() + ": section '" + name + "' must be a map of key: value");
  for (const std::string& key : s.keys())
    if (!known.count(key)) {
      std::string list;
      for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
      throw ConfigError(where() + ": unknown key '" + name + "." + key + "' (known keys: " + list + ")");
    }
}

void ConfigReader::finish() {
  if (fs_.isOpened() && fs_.root().isMap())
    for (const std::string& key : fs_.root().keys())
      if (!sections_read_.count(key)) {
        std::string list;
        for (const auto& k : sections_read_) list += (list.empty() ? "" : ", ") + k;
        throw ConfigError(where() + ": unknown section '" + key + "' (known sections: " + list + ")");
      }
  for (const auto& [k, v] : overrides_)
    if (!used_overrides_.count(k))
      throw ConfigError("override '" + k + "=" + v + "': unknown key '" + k + "'");
}

#define SD_BAD(what) throw ConfigError(where() + ": '" + s + "." + k + "' " + what)

void ConfigReader::readField(const std::string& s, const std::string& k, int& v) {
  if (const std::string* o = override(s, k)) {
    if (!parseInt(*o, v)) SD_BAD("must be an integer, got '" + *o + "'");
    return;
  }
  cv::FileNode n = node(s, k);
  if (n.empty()) return;
  if (n.isInt()) {
    v = static_cast<int>(n);
  } else if (n.isReal() && std::floor(static_cast<double>(n)) == static_cast<double>(n)) {
    v = static_cast<int>(static_cast<double>(n));
  } else {
    SD_BAD("must be an integer");
  }
}

void ConfigReader::readField(const std::string& s, const std::string& k, double& v) {
  if (const std::string* o = override(s, k)) {
    if (!parseDouble(*o, v)) SD_BAD("must be a number, got '" + *o + "'");
    return;
  }
  cv::FileNode n = node(s, k);
  if (n.empty()) return;
  if (!n.isInt() && !n.isReal()) SD_BAD("must be a number");
  v = static_cast<double>(n);
  if (!std::isfinite(v)) SD_BAD("must be finite");
}

void ConfigReader::readField(const std::string& s, const std::string& k, bool& v) {
  auto fromText = [&](const std::string& t) {
    if (t == "true" || t == "True" || t == "1" || t == "yes") return true;
    if (t == "false" || t == "False" || t == "0" || t == "no") return false;
    SD_BAD("must be true or false, got '" + t + "'");
  };
  if (const std::string* o = override(s, k)) {
    v = fromText(trim(*o));
    return;
  }
  cv::FileNode n = node(s, k);
  if (n.empty()) return;
  if (n.isInt()) {
    v = static_cast<int>(n) != 0;
  } else if (n.isString()) {
    v = fromText(stripInlineComment(static_cast<std::string>(n)));
  } else {
    SD_BAD("must be true or false");
  }
}

void ConfigReader::readField(const std::string& s, const std::string& k, std::string& v) {
  if (const std::string* o = override(s, k)) {
    v = *o;
    return;
  }
  cv::FileNode n = node(s, k);
  if (n.empty()) return;
  if (!n.isString()) SD_BAD("must be a string");
  v = stripInlineComment(static_cast<std::string>(n));
}

void ConfigReader::readField(const std::string& s, const std::string& k, std::vector<double>& v) {
  if (const std::string* o = override(s, k)) {
    v.clear();
    for (const auto& part : splitList(*o)) {
      double d = 0;
      if (!parseDouble(part, d)) SD_BAD("must be a list of numbers, got '" + *o + "'");
      v.push_back(d);
    }
    return;
  }
  cv::FileNode n = node(s, k);
  if (n.empty()) return;
  if (!n.isSeq()) SD_BAD("must be a list of numbers, like [1, 2, 3]");
  v.clear();
  for (const auto& e : n) {
    if (!e.isInt() && !e.isReal()) SD_BAD("must be a list of numbers");
    v.push_back(static_cast<double>(e));
  }
}

void ConfigReader::readField(const std::string& s, const std::string& k, std::vector<int>& v) {
  std::vector<double> d(v.begin(), v.end());
  readField(s, k, d);
  v.clear();
  for (double x : d) {
    if (std::floor(x) != x) SD_BAD("must be a list of integers");
    v.push_back(static_cast<int>(x));
  }
}

#undef SD_BAD

std::string ConfigDumper::toText(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

std::string ConfigDumper::toText(const std::vector<double>& v) {
  std::string out = "[";
  for (size_t i = 0; i < v.size(); ++i) out += (i ? ", " : "") + toText(v[i]);
  return out + "]";
}

std::string ConfigDumper::toText(const std::vector<int>& v) {
  std::string out = "[";
  for (size_t i = 0; i < v.size(); ++i) out += (i ? ", " : "") + std::to_string(v[i]);
  return out + "]";
}

}  // namespace sd
