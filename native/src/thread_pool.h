#pragma once
/// \file thread_pool.h
/// A small fixed-size thread pool behind one primitive, parallel_for.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace sb {

/// Runs blocks of an index range on a fixed set of worker threads.
///
/// The range is cut into blocks of a fixed size that depends only on the range and the grain, and
/// each block is processed by exactly one call of the body. Which thread runs a block varies from
/// run to run, so the body must not let results depend on the worker (per-worker scratch memory is
/// fine as long as it carries no state between blocks).
class ThreadPool {
public:
    /// Body of a parallel loop: processes [begin, end) using the scratch slot `worker` (0..size()-1).
    using Body = std::function<void(int64_t begin, int64_t end, int worker)>;

    /// Starts `threads` - 1 workers (the calling thread also works); threads <= 0 means all cores.
    explicit ThreadPool(int threads);
    ~ThreadPool();
    ThreadPool(const ThreadPool&) = delete;
    ThreadPool& operator=(const ThreadPool&) = delete;

    /// Number of threads that execute work, the caller included.
    int size() const { return int(workers_.size()) + 1; }

    /// Calls body on every block of [begin, end), `grain` indices per block; returns when all are
    /// done. Ranges of at most one block run on the calling thread. An exception thrown by a body is
    /// rethrown here after the other blocks have finished.
    void parallel_for(int64_t begin, int64_t end, int64_t grain, const Body& body);

private:
    void worker_loop(int worker);
    void run_blocks(int worker);

    std::vector<std::thread> workers_;
    std::mutex mutex_;
    std::condition_variable wake_;
    std::condition_variable done_;
    const Body* body_ = nullptr;
    int64_t begin_ = 0, end_ = 0, grain_ = 1;
    std::atomic<int64_t> next_block_{0};
    int64_t block_count_ = 0;
    int busy_workers_ = 0;
    uint64_t generation_ = 0;
    bool stopping_ = false;
    std::exception_ptr error_;
};

}  // namespace sb
