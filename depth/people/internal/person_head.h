#pragma once
// A person's head in an instance mask: the widest rows from the top of the mask
// until the width drops at the neck. Its width in pixels with a known head size
// gives the person's depth when the feet are hidden (ground_contact.h), and it
// labels the person segmenter's scale output in training (train_segmenter.h).
#include <vector>

namespace dnd {

struct PersonHead {
  int width_px = 0;   // widest run in the head rows (0 = no head found)
  int row = -1;       // image row of that width
  int last_row = -1;  // last image row examined as head (the neck or the search limit)
  bool neck = false;  // the search ended where the width drops (a head-shaped top)
};

// `row_width[i]`: the longest run of the instance's pixels in image row top + i.
PersonHead MeasureHead(const std::vector<int>& row_width, int top);

}  // namespace dnd
