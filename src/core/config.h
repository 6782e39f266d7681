#pragma once
// Maps YAML sections (read with cv::FileStorage) onto options structs.
//
// Every options struct lists its fields once, in a visit() member:
//   template <class V> void visit(V& v) { v("max_corners", max_corners); v("ratio", ratio); }
// and says what is wrong with its values in `std::string check() const` (empty when fine).
// ConfigReader::section() reads one section onto such a struct: an unknown key, a value of the wrong type
// and a value that check() rejects are errors that name the file and the key.
#include <array>
#include <map>
#include <opencv2/core.hpp>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace sd {

class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class ConfigReader {
 public:
  /// Opens a YAML file; an empty path reads nothing, so every section keeps its defaults.
  explicit ConfigReader(const std::string& path);
  /// Parses YAML text; `name` stands for the file in messages.
  static ConfigReader fromText(const std::string& yaml, const std::string& name);

  /// "section.key=value" assignments that win over the file (as from a --set flag).
  void addOverride(const std::string& assignment);

  /// Reads section `name` onto `opt`, then runs opt.check(). Throws ConfigError naming file and key.
  template <class Opt>
  void section(const std::string& name, Opt& opt) {
    FieldReader r(*this, name);
    opt.visit(r);
    finishSection(name, r.known());
    if (std::string err = opt.check(); !err.empty()) throw ConfigError(where() + ": " + name + ": " + err);
  }

  /// Throws on a top-level section or an override that no section() call consumed.
  void finish();

  const std::string& file() const { return file_; }

  /// Reads one field; public so that visit() templates can name it.
  class FieldReader {
   public:
    FieldReader(ConfigReader& owner, std::string section) : owner_(owner), section_(std::move(section)) {}
    template <class T>
    void operator()(const char* key, T& field) {
      known_.insert(key);
      owner_.readField(section_, key, field);
    }
    const std::set<std::string>& known() const { return known_; }

   private:
    ConfigReader& owner_;
    std::string section_;
    std::set<std::string> known_;
  };

 private:
  ConfigReader() = default;
  std::string where() const { return file_.empty() ? std::string("<defaults>") : file_; }
  cv::FileNode node(const std::string& section, const std::string& key) const;
  const std::string* override(const std::string& section, const std::string& key);
  void finishSection(const std::string& name, const std::set<std::string>& known);

  void readField(const std::string& s, const std::string& k, int& v);
  void readField(const std::string& s, const std::string& k, double& v);
  void readField(const std::string& s, const std::string& k, bool& v);
  void readField(const std::string& s, const std::string& k, std::string& v);
  void readField(const std::string& s, const std::string& k, std::vector<double>& v);
  void readField(const std::string& s, const std::string& k, std::vector<int>& v);
  template <std::size_t N>
  void readField(const std::string& s, const std::string& k, std::array<int, N>& v) {
    std::vector<int> tmp(v.begin(), v.end());
    readField(s, k, tmp);
    if (tmp.size() != N)
      throw ConfigError(where() + ": '" + s + "." + k + "' needs " + std::to_string(N) + " values, got " +
                        std::to_string(tmp.size()));
    std::copy(tmp.begin(), tmp.end(), v.begin());
  }

  std::string file_;
  cv::FileStorage fs_;
  std::map<std::string, std::string> overrides_;  // "section.key" -> value text
  std::set<std::string> used_overrides_;
  std::set<std::string> sections_read_;
};

/// Collects "key = value" lines of an options struct (for logs and result files).
class ConfigDumper {
 public:
  template <class T>
  void operator()(const char* key, const T& field) {
    items.emplace_back(key, toText(field));
  }
  std::vector<std::pair<std::string, std::string>> items;

 private:
  static std::string toText(int v) { return std::to_string(v); }
  static std::string toText(double v);
  static std::string toText(bool v) { return v ? "true" : "false"; }
  static std::string toText(const std::string& v) { return v; }
  static std::string toText(const std::vector<double>& v);
  static std::string toText(const std::vector<int>& v);
  template <std::size_t N>
  static std::string toText(const std::array<int, N>& v) {
    return toText(std::vector<int>(v.begin(), v.end()));
  }
};

}  // namespace sd
