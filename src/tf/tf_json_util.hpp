#pragma once
// Private helpers of the TF readers (tf_json.cpp, paraview_preset.cpp): typed access to parsed JSON
// that throws InputError("<file>", "<json pointer>: <problem>").
#include <cmath>
#include <initializer_list>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.hpp"
#include "tf/transfer_function.hpp"

namespace lhvis::tfjson {

using nlohmann::json;

// Parses JSON text; a syntax error (or a number out of double's range) becomes InputError(subject, "not valid JSON: ... line L, column C ...").
inline json parseJsonText(std::string_view text, const std::string& subject) {
  try {
    return json::parse(text.begin(), text.end());
  } catch (const json::parse_error& e) {
    std::string m = e.what();
    // Drop nlohmann's "[json.exception.parse_error.101] " prefix: users need the position, not the id.
    if (const auto p = m.find("] "); m.rfind("[json.exception", 0) == 0 && p != std::string::npos) m = m.substr(p + 2);
    throw InputError(subject, "not valid JSON: " + m);
  } catch (const json::exception& e) {
    // A number beyond double's range ("1e999") is json::out_of_range 406, not a parse_error.
    std::string m = e.what();
    if (const auto p = m.find("] "); m.rfind("[json.exception", 0) == 0 && p != std::string::npos) m = m.substr(p + 2);
    throw InputError(subject, "not valid JSON: " + m);
  }
}

// The shortest decimal that reads back as the same float, as a double: 0.4f is written "0.4", not
// "0.4000000059604645".
inline double shortFloat(float v) { return std::stod(fmt::format("{}", v)); }

class Reader {
 public:
  explicit Reader(std::string subject) : subject_(std::move(subject)) {}
  const std::string& subject() const { return subject_; }

  [[noreturn]] void fail(const std::string& pointer, const std::string& problem) const {
    throw InputError(subject_, (pointer.empty() ? std::string("/") : pointer) + ": " + problem);
  }

  const json& at(const json& obj, const std::string& ptr, const char* key) const {
    const auto it = obj.find(key);
    if (it == obj.end()) fail(ptr, fmt::format("the field \"{}\" is missing", key));
    return *it;
  }
  void allowKeys(const json& obj, const std::string& ptr, std::initializer_list<const char*> keys) const {
    for (const auto& [k, v] : obj.items()) {
      bool known = false;
      for (const char* a : keys) known = known || k == a;
      if (!known) {
        std::string list;
        for (const char* a : keys) list += (list.empty() ? "" : ", ") + std::string(a);
        fail(ptr, fmt::format("unknown field \"{}\" (known: {})", k, list));
      }
    }
  }
  const json& object(const json& v, const std::string& ptr) const {
    if (!v.is_object()) fail(ptr, fmt::format("expected an object, got {}", v.type_name()));
    return v;
  }
  const json& array(const json& v, const std::string& ptr) const {
    if (!v.is_array()) fail(ptr, fmt::format("expected an array, got {}", v.type_name()));
    return v;
  }
  double number(const json& v, const std::string& ptr) const {
    if (!v.is_number()) fail(ptr, fmt::format("expected a number, got {}", v.type_name()));
    const double d = v.get<double>();
    if (!std::isfinite(d)) fail(ptr, "must be finite");
    return d;
  }
  int integer(const json& v, const std::string& ptr, int lo, int hi) const {
    const double d = number(v, ptr);
    if (d != std::floor(d)) fail(ptr, fmt::format("expected an integer, got {}", d));
    if (d < lo || d > hi) fail(ptr, fmt::format("must lie in [{}, {}], got {}", lo, hi, d));
    return static_cast<int>(d);
  }
  std::string string(const json& v, const std::string& ptr) const {
    if (!v.is_string()) fail(ptr, fmt::format("expected a string, got {}", v.type_name()));
    return v.get<std::string>();
  }
  std::string optString(const json& obj, const std::string& ptr, const char* key) const {
    return obj.contains(key) ? string(obj[key], ptr + "/" + key) : std::string();
  }
  bool boolean(const json& v, const std::string& ptr) const {
    if (!v.is_boolean()) fail(ptr, fmt::format("expected true or false, got {}", v.type_name()));
    return v.get<bool>();
  }
  float unit(const json& v, const std::string& ptr) const {
    const double d = number(v, ptr);
    if (d < 0 || d > 1) fail(ptr, fmt::format("must lie in [0, 1], got {}", d));
    return static_cast<float>(d);
  }
  // "color": [r, g, b] and "opacity": a, each in [0, 1].
  Color4 color(const json& obj, const std::string& ptr) const {
    const json& c = array(at(obj, ptr, "color"), ptr + "/color");
    if (c.size() != 3) fail(ptr + "/color", fmt::format("expected [r, g, b], got {} numbers", c.size()));
    Color4 out;
    out.r = unit(c[0], ptr + "/color/0");
    out.g = unit(c[1], ptr + "/color/1");
    out.b = unit(c[2], ptr + "/color/2");
    out.a = unit(at(obj, ptr, "opacity"), ptr + "/opacity");
    return out;
  }
  Point2 point(const json& v, const std::string& ptr) const {
    if (!v.is_array() || v.size() != 2) fail(ptr, "expected a pair of numbers [x, y]");
    return {number(v[0], ptr + "/0"), number(v[1], ptr + "/1")};
  }
  std::vector<Point2> points(const json& v, const std::string& ptr) const {
    array(v, ptr);
    std::vector<Point2> out;
    for (std::size_t i = 0; i < v.size(); ++i) out.push_back(point(v[i], fmt::format("{}/{}", ptr, i)));
    return out;
  }

 private:
  std::string subject_;
};

}  // namespace lhvis::tfjson
