// Minimal placeholder (the web helper's page replaces it): shows the latest frame as text.
"use strict";
const es = new EventSource("/api/stream");
es.addEventListener("frame", (e) => {
  document.getElementById("state").textContent = e.data;
});
