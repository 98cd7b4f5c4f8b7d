// The viewer's file dialog (gui/widgets.hpp): an ImGui modal over the folder listing of
// app/widget_logic. Every file system call takes an error_code: a folder that vanished or cannot
// be read shows its error in the dialog and the viewer keeps running.
#include <algorithm>
#include <cfloat>
#include <string>
#include <system_error>

#include <imgui.h>
#include <imgui_stdlib.h>

#include "app/gui/widgets.hpp"

namespace lhvis::app::gui {
namespace fs = std::filesystem;
namespace {

const ImVec4 kFolderColor{0.95f, 0.80f, 0.45f, 1.0f};
const ImVec4 kErrorColor{1.0f, 0.45f, 0.4f, 1.0f};
const ImVec4 kMessageColor{1.0f, 0.85f, 0.4f, 1.0f};

void enterFolder(FileDialog& d, const fs::path& folder) {
  d.folder = normalizedFolder(folder);
  d.name.clear();
  d.message.clear();
}

}  // namespace

bool fileDialog(FileDialog& d, fs::path& chosen) {
  if (!d.open) return false;
  const std::string popup = d.title + "##lhvis.fileDialog";
  if (!ImGui::IsPopupOpen(popup.c_str())) {
    ImGui::OpenPopup(popup.c_str());
    std::error_code ec;
    if (d.folder.empty()) d.folder = fs::current_path(ec);
    d.folder = normalizedFolder(d.folder);
    d.listing = {};  // the folder may have changed since the dialog was last open
    d.message.clear();
  }
  if (d.listing.folder != d.folder) d.listing = listDirectory(d.folder, d.extensions, d.showHidden);

  const ImGuiViewport* viewport = ImGui::GetMainViewport();
  ImGui::SetNextWindowPos(viewport->GetCenter(), ImGuiCond_Appearing, ImVec2(0.5f, 0.5f));
  ImGui::SetNextWindowSize(ImVec2(std::min(760.0f, viewport->Size.x * 0.9f), std::min(520.0f, viewport->Size.y * 0.9f)),
                           ImGuiCond_Appearing);
  // Opaque: the plots behind a translucent dialog make its list hard to read.
  ImGui::SetNextWindowBgAlpha(1.0f);
  bool keepOpen = true;
  if (!ImGui::BeginPopupModal(popup.c_str(), &keepOpen)) {
    if (!keepOpen) d.open = false;  // the title bar's close button
    return false;
  }

  // What the user did this frame, applied after the listing has been drawn (not while iterating it).
  enum class Action { None, Up, Refresh, Enter, Choose, ChooseFolder, Cancel };
  Action action = Action::None;
  std::string entered;  // the folder entry double-clicked

  if (ImGui::Button("Up")) action = Action::Up;
  ImGui::SameLine();
  if (ImGui::Button("Refresh")) action = Action::Refresh;
  ImGui::SameLine();
  ImGui::AlignTextToFramePadding();
  ImGui::TextUnformatted(d.folder.string().c_str());

  // The listing takes the height the rows below leave: a status line, the name, the buttons.
  const ImGuiStyle& style = ImGui::GetStyle();
  const float footer =
      ImGui::GetTextLineHeightWithSpacing() + 2 * ImGui::GetFrameHeightWithSpacing() + style.ItemSpacing.y;
  const ImGuiTableFlags flags =
      ImGuiTableFlags_ScrollY | ImGuiTableFlags_RowBg | ImGuiTableFlags_BordersOuter | ImGuiTableFlags_BordersInnerV;
  int folders = 0, files = 0;
  if (ImGui::BeginTable("entries", 2, flags,
                        ImVec2(0, std::max(ImGui::GetFrameHeight() * 3, ImGui::GetContentRegionAvail().y - footer)))) {
    ImGui::TableSetupScrollFreeze(0, 1);
    ImGui::TableSetupColumn("Name", ImGuiTableColumnFlags_WidthStretch);
    ImGui::TableSetupColumn("Size", ImGuiTableColumnFlags_WidthFixed, ImGui::CalcTextSize("000.0 MB").x);
    ImGui::TableHeadersRow();
    for (const DirEntry& e : d.listing.entries) {
      (e.folder ? folders : files) += 1;
      ImGui::TableNextRow();
      ImGui::TableNextColumn();
      // Folders in their own colour with a trailing slash: a DICOM series is a folder, and the eye
      // should find folders and volumes apart without icons.
      if (e.folder) ImGui::PushStyleColor(ImGuiCol_Text, kFolderColor);
      const std::string label = e.folder ? e.name + "/" : e.name;
      const bool clicked = ImGui::Selectable(
          label.c_str(), d.name == e.name, ImGuiSelectableFlags_SpanAllColumns | ImGuiSelectableFlags_AllowDoubleClick);
      if (e.folder) ImGui::PopStyleColor();
      if (clicked) {
        d.name = e.name;
        d.message.clear();
        if (ImGui::IsMouseDoubleClicked(ImGuiMouseButton_Left)) {
          if (e.folder) {
            action = Action::Enter;
            entered = e.name;
          } else {
            action = Action::Choose;
          }
        }
      }
      ImGui::TableNextColumn();
      if (!e.folder) {
        const std::string size = formatSize(e.size);
        ImGui::SetCursorPosX(ImGui::GetCursorPosX() + ImGui::GetColumnWidth() - ImGui::CalcTextSize(size.c_str()).x);
        ImGui::TextDisabled("%s", size.c_str());
      }
    }
    ImGui::EndTable();
  }

  // The status line: the folder's error, else the last action's message, else what is listed.
  if (!d.listing.error.empty()) {
    ImGui::TextColored(kErrorColor, "%s", d.listing.error.c_str());
  } else if (!d.message.empty()) {
    ImGui::TextColored(kMessageColor, "%s", d.message.c_str());
  } else if (d.save && !d.name.empty()) {
    // Say what Save will write: the extension it adds, and whether a file is replaced.
    const fs::path target = resolveName(d.folder, withDefaultExtension(d.name, d.extensions));
    std::error_code ec;
    const bool replaces = fs::is_regular_file(target, ec);
    ImGui::TextDisabled("%s %s", replaces ? "replaces" : "saves", target.string().c_str());
  } else {
    ImGui::TextDisabled("%d folders, %d %sfiles", folders, files, d.extensions.empty() ? "" : "matching ");
  }

  ImGui::AlignTextToFramePadding();
  ImGui::TextUnformatted("Name");
  ImGui::SameLine();
  ImGui::SetNextItemWidth(-FLT_MIN);
  if (ImGui::IsWindowAppearing()) ImGui::SetKeyboardFocusHere();
  if (ImGui::InputText("##name", &d.name, ImGuiInputTextFlags_EnterReturnsTrue)) action = Action::Choose;

  const bool canOpenFolder = !d.save;
  if (canOpenFolder) {
    if (ImGui::Button("Open folder")) action = Action::ChooseFolder;
    if (ImGui::IsItemHovered()) {
      ImGui::SetTooltip("Open the folder named above, else this folder, as one volume (a DICOM series)");
    }
    ImGui::SameLine();
  }
  if (ImGui::Checkbox("Show hidden", &d.showHidden)) action = Action::Refresh;
  const char* confirm = d.save ? "Save" : "Open";
  const float buttonsWidth =
      ImGui::CalcTextSize(confirm).x + ImGui::CalcTextSize("Cancel").x + 4 * style.FramePadding.x + style.ItemSpacing.x;
  ImGui::SameLine(std::max(ImGui::GetCursorPosX(), ImGui::GetWindowContentRegionMax().x - buttonsWidth));
  ImGui::BeginDisabled(d.name.empty());
  if (ImGui::Button(confirm)) action = Action::Choose;
  ImGui::EndDisabled();
  ImGui::SameLine();
  if (ImGui::Button("Cancel")) action = Action::Cancel;
  if (ImGui::IsWindowFocused(ImGuiFocusedFlags_RootAndChildWindows) &&
      ImGui::IsKeyPressed(ImGui::GetKeyIndex(ImGuiKey_Escape), false)) {
    action = Action::Cancel;
  }

  bool done = false;
  std::error_code ec;
  switch (action) {
    case Action::None:
      break;
    case Action::Up:
      enterFolder(d, parentFolder(d.folder));
      break;
    case Action::Refresh:
      d.listing = listDirectory(d.folder, d.extensions, d.showHidden);
      break;
    case Action::Enter:
      enterFolder(d, d.folder / entered);
      break;
    case Action::Choose: {
      if (d.name.empty()) break;
      const std::string name = d.save ? withDefaultExtension(d.name, d.extensions) : d.name;
      const fs::path target = resolveName(d.folder, name);
      if (fs::is_directory(target, ec)) {
        enterFolder(d, target);  // a folder typed or chosen: go into it, as every file dialog does
      } else if (!d.save && !fs::exists(target, ec)) {
        d.message = "no such file: " + target.string();
      } else if (d.save && !fs::is_directory(target.parent_path(), ec)) {
        d.message = "no such folder: " + target.parent_path().string();
      } else {
        chosen = target;
        done = true;
      }
      break;
    }
    case Action::ChooseFolder: {
      const fs::path named = resolveName(d.folder, d.name);
      chosen = !d.name.empty() && fs::is_directory(named, ec) ? named : d.folder;
      done = true;
      break;
    }
    case Action::Cancel:
      d.open = false;
      ImGui::CloseCurrentPopup();
      break;
  }
  if (done) {
    d.open = false;
    ImGui::CloseCurrentPopup();
  }
  ImGui::EndPopup();
  return done;
}

}  // namespace lhvis::app::gui
