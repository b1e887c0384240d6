#include "client/dashboard/assets.h"

#include <map>
#include <string>

namespace erpo::client::dashboard {
namespace {

std::string_view ContentTypeOf(std::string_view path) {
  const auto ends_with = [&](std::string_view suffix) { return path.ends_with(suffix); };
  if (ends_with(".html")) return "text/html; charset=utf-8";
  if (ends_with(".css")) return "text/css; charset=utf-8";
  if (ends_with(".js")) return "text/javascript; charset=utf-8";
  if (ends_with(".svg")) return "image/svg+xml";
  if (ends_with(".png")) return "image/png";
  return "application/octet-stream";
}

}  // namespace

const Asset* FindAsset(std::string_view path) {
  static const auto* assets = [] {
    auto* table = new std::map<std::string, Asset, std::less<>>();
    for (unsigned long i = 0; i < internal::kNumAssets; ++i) {
      const internal::EmbeddedFile& file = internal::kAssets[i];
      const std::string_view bytes(reinterpret_cast<const char*>(file.data), file.size);
      (*table)[file.path] = Asset{bytes, ContentTypeOf(file.path)};
    }
    return table;
  }();
  const auto it = assets->find(path);
  return it == assets->end() ? nullptr : &it->second;
}

}  // namespace erpo::client::dashboard
