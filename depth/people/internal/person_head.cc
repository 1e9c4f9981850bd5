#include "depth/people/internal/person_head.h"

#include <algorithm>

namespace dnd {

PersonHead MeasureHead(const std::vector<int>& row_width, int top) {
  PersonHead head;
  for (int i = 0; i < static_cast<int>(row_width.size()); ++i) {
    head.last_row = top + i;
    if (row_width[i] > head.width_px) head.width_px = row_width[i], head.row = top + i;
    if (i > 2 && row_width[i] < 0.8 * head.width_px) {
      head.neck = true;
      break;
    }
    // A head is about as tall as wide: a mask that keeps widening is no head.
    if (i > 1.6 * std::max(head.width_px, 3)) break;
  }
  return head;
}

}  // namespace dnd
