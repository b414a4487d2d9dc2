#include "thread_pool.h"

#include <algorithm>

namespace sb {

ThreadPool::ThreadPool(int threads) {
    if (threads <= 0) threads = int(std::max(1u, std::thread::hardware_concurrency()));
    for (int i = 1; i < threads; ++i) workers_.emplace_back([this, i] { worker_loop(i); });
}

ThreadPool::~ThreadPool() {
    {
        std::lock_guard<std::mutex> lock(mutex_);
        stopping_ = true;
    }
    wake_.notify_all();
    for (auto& t : workers_) t.join();
}

void ThreadPool::run_blocks(int worker) {
    for (;;) {
        const int64_t block = next_block_.fetch_add(1);
        if (block >= block_count_) return;
        const int64_t b = begin_ + block * grain_;
        const int64_t e = std::min(end_, b + grain_);
        try {
            (*body_)(b, e, worker);
        } catch (...) {
            std::lock_guard<std::mutex> lock(mutex_);
            if (!error_) error_ = std::current_exception();
            next_block_.store(block_count_);  // stop handing out work
        }
    }
}

void ThreadPool::worker_loop(int worker) {
    uint64_t seen = 0;
    for (;;) {
        {
            std::unique_lock<std::mutex> lock(mutex_);
            wake_.wait(lock, [&] { return stopping_ || generation_ != seen; });
            if (stopping_) return;
            seen = generation_;
        }
        run_blocks(worker);
        {
            std::lock_guard<std::mutex> lock(mutex_);
            if (--busy_workers_ == 0) done_.notify_all();
        }
    }
}

void ThreadPool::parallel_for(int64_t begin, int64_t end, int64_t grain, const Body& body) {
    if (end <= begin) return;
    grain = std::max<int64_t>(1, grain);
    const int64_t blocks = (end - begin + grain - 1) / grain;
    if (blocks == 1 || workers_.empty()) {
        for (int64_t b = begin; b < end; b += grain) body(b, std::min(end, b + grain), 0);
        return;
    }
    {
        std::lock_guard<std::mutex> lock(mutex_);
        body_ = &body;
        begin_ = begin;
        end_ = end;
        grain_ = grain;
        block_count_ = blocks;
        next_block_.store(0);
        busy_workers_ = int(workers_.size());
        error_ = nullptr;
        ++generation_;
    }
    wake_.notify_all();
    run_blocks(0);
    std::exception_ptr error;
    {
        std::unique_lock<std::mutex> lock(mutex_);
        done_.wait(lock, [&] { return busy_workers_ == 0; });
        body_ = nullptr;
        error = error_;
        error_ = nullptr;
    }
    if (error) std::rethrow_exception(error);
}

}  // namespace sb
