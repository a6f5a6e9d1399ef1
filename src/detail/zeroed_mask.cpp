// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "detail/zeroed_mask.hpp"

#include <cstdlib>
#include <new>

namespace snow::detail {
namespace {

// cv::MatAllocator that takes zeroed memory from calloc and returns it with free. Stateless.
class CallocAllocator final : public cv::MatAllocator {
 public:
  cv::UMatData* allocate(int dims, const int* sizes, int type, void* data0, std::size_t* step,
                         cv::AccessFlag /*flags*/, cv::UMatUsageFlags /*usage*/) const override {
    std::size_t total = CV_ELEM_SIZE(type);
    for (int i = dims - 1; i >= 0; --i) {
      if (step != nullptr) {
        if (data0 != nullptr && step[i] != cv::Mat::AUTO_STEP) {
          total = step[i];
        } else {
          step[i] = total;
        }
      }
      total *= static_cast<std::size_t>(sizes[i]);
    }
    void* data = data0 != nullptr ? data0 : std::calloc(total > 0 ? total : 1, 1);
    if (data == nullptr) throw std::bad_alloc();
    auto* u = new cv::UMatData(this);
    u->data = u->origdata = static_cast<uchar*>(data);
    u->size = total;
    if (data0 != nullptr) u->flags |= cv::UMatData::USER_ALLOCATED;
    return u;
  }

  bool allocate(cv::UMatData* u, cv::AccessFlag /*flags*/, cv::UMatUsageFlags /*usage*/) const override {
    return u != nullptr;
  }

  void deallocate(cv::UMatData* u) const override {
    if (u == nullptr) return;
    if ((u->flags & cv::UMatData::USER_ALLOCATED) == 0) std::free(u->origdata);
    delete u;
  }
};

const cv::MatAllocator* calloc_allocator() {
  // Never destroyed: masks may outlive any static object.
  static const CallocAllocator* const instance = new CallocAllocator();
  return instance;
}

}  // namespace

cv::Mat1b zeroed_mask(cv::Size size) {
  cv::Mat1b mask;
  mask.allocator = const_cast<cv::MatAllocator*>(calloc_allocator());
  mask.create(size);
  return mask;
}

cv::Mat1b copy_mask(const cv::Mat1b& mask, const cv::Rect& bounds_px) {
  const cv::Rect inside = bounds_px & cv::Rect(0, 0, mask.cols, mask.rows);
  if (bounds_px.empty()) return mask.clone();
  cv::Mat1b out = zeroed_mask(mask.size());
  if (!inside.empty()) mask(inside).copyTo(out(inside));
  return out;
}

}  // namespace snow::detail
