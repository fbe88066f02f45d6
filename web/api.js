// Thin JSON client of the dashboard API; errors carry the server's own message.

export class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

export async function getJSON(path, options = {}) {
  const response = await fetch(path, { headers: { Accept: "application/json" }, ...options });
  if (!response.ok) {
    let message = `${response.status} ${response.statusText}`;
    try {
      const body = await response.json();
      if (typeof body.detail === "string") message = body.detail;
    } catch {
      // not JSON: keep the status line
    }
    throw new ApiError(response.status, message);
  }
  return response.json();
}

export const runPath = (runId) => `/api/runs/${encodeURIComponent(runId)}`;

// A resource more than one card reads: fetched once and shared until `forget()` says it is
// stale. A failed fetch is not kept, so the next reader asks again.
function sharedResource(path) {
  let pending = null;
  return {
    get() {
      if (pending === null) {
        const request = getJSON(path);
        pending = request;
        request.catch(() => {
          if (pending === request) pending = null;
        });
      }
      return pending;
    },
    forget() {
      pending = null;
    },
  };
}

// A sweep's trials name their runs, with each one's status and step.
export const sweeps = sharedResource("/api/sweeps");
// The served runs compared (GET /api/comparison): the compare card and the summary read the same
// one, forgotten whenever a run grows or joins.
export const comparison = sharedResource("/api/comparison");

// A run's stages (GET /api/runs/{id}/stages): the slider, the timeline and the check card all
// number stages by them, so they are fetched once per run and forgotten when it grows.
const stagesByRun = new Map();
export const runStages = {
  get(runId) {
    if (!stagesByRun.has(runId)) stagesByRun.set(runId, sharedResource(`${runPath(runId)}/stages`));
    return stagesByRun.get(runId).get();
  },
  forget(runId) {
    stagesByRun.delete(runId);
  },
  forgetAll() {
    stagesByRun.clear();
  },
};

// Whether a run (its GET /api/runs entry) was imported without a policy (a log of transitions,
// weights only): it never has one to replay or check, where a run in training has none yet.
export function withoutPolicy(run) {
  return Boolean(run && run.provenance && !run.training && run.checkpoints === 0);
}
