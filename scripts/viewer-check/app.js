// Mounts Foxglove Studio with in-memory settings and one layout: npd-rt's
// docs/foxglove-layout.json, served at /layout.json. The log comes from the
// page's deep link (?ds=remote-file&ds.url=...), as in Studio's web build.
"use strict";

class MemoryConfiguration {
  constructor(values) {
    this.values = new Map(Object.entries(values));
    this.listeners = new Map();
  }
  get(key) {
    return this.values.get(key);
  }
  async set(key, value) {
    this.values.set(key, value);
    for (const cb of this.listeners.get(key) ?? []) cb(value);
  }
  addChangeListener(key, cb) {
    if (!this.listeners.has(key)) this.listeners.set(key, new Set());
    this.listeners.get(key).add(cb);
  }
  removeChangeListener(key, cb) {
    this.listeners.get(key)?.delete(cb);
  }
}

class MemoryLayoutStorage {
  constructor(layouts) {
    this.byNamespace = new Map();
    this.initial = layouts;
  }
  table(namespace) {
    if (!this.byNamespace.has(namespace)) {
      this.byNamespace.set(namespace, new Map(this.initial.map((l) => [l.id, l])));
    }
    return this.byNamespace.get(namespace);
  }
  async list(namespace) {
    return [...this.table(namespace).values()];
  }
  async get(namespace, id) {
    return this.table(namespace).get(id);
  }
  async put(namespace, layout) {
    this.table(namespace).set(layout.id, layout);
    return layout;
  }
  async delete(namespace, id) {
    this.table(namespace).delete(id);
  }
  async importLayouts() {}
}

async function main() {
  const layoutData = await (await fetch("/layout.json")).json();
  const layout = {
    id: "npd-rt",
    name: "npd-rt",
    permission: "CREATOR_WRITE",
    baseline: { data: layoutData, savedAt: new Date().toISOString() },
    working: undefined,
    syncInfo: undefined,
  };
  await self.initI18n();
  const app = React.createElement(self.App, {
    deepLinks: [window.location.href],
    appConfiguration: new MemoryConfiguration({}),
    dataSources: [new self.RemoteDataSourceFactory(), new self.McapLocalDataSourceFactory()],
    layoutStorage: new MemoryLayoutStorage([layout]),
    extensionLoaders: [],
    enableGlobalCss: true,
  });
  ReactDOM.render(app, document.getElementById("root"));
}

main().catch((err) => {
  console.error("npd-rt viewer check: mounting failed:", err);
});
