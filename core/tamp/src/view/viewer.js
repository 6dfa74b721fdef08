// metatamp plan viewer: a small WebGL renderer (depth buffer, Lambert
// lighting), no third-party code. The page's data (meshes, sampled body
// poses, steps, failed attempts) is the JSON in #data, written by
// metatamp_tamp::view. URL: ?t=SECONDS opens paused at that time,
// ?attempt=K opens failed attempt K (1-based).
(function () {
  "use strict";
  var statusEl = document.getElementById("status");
  function setStatus(state, text) {
    statusEl.setAttribute("data-state", state);
    statusEl.textContent = text;
  }
  window.addEventListener("error", function (e) {
    setStatus("error", "error: " + (e.message || e));
  });

  function fail(e) {
    setStatus("error", "error: " + (e && e.message ? e.message : e));
  }
  // Inflate's tables (RFC 1951, 3.2.5 and 3.2.7), before the start below uses them.
  var LBASE = [3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59, 67, 83, 99, 115, 131, 163, 195, 227, 258];
  var LEXT = [0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0];
  var DBASE = [1, 2, 3, 4, 5, 7, 9, 13, 17, 25, 33, 49, 65, 97, 129, 193, 257, 385, 513, 769, 1025, 1537, 2049, 3073, 4097, 6145, 8193, 12289, 16385, 24577];
  var DEXT = [0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 13, 13];
  var ORDER = [16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15];
  // The binary data (meshes, poses) is one zlib stream: inflate it, then
  // start. Synchronously, with our own inflate below: the page is drawn
  // before load ends (headless screenshots see it), in any browser.
  try {
    var D = JSON.parse(document.getElementById("data").textContent);
    var buf = inflate(new Uint8Array(b64(D.blob)), D.blobBytes).buffer;
    main(D, buf);
  } catch (e) {
    fail(e);
    throw e;
  }

  // --- inflate (RFC 1950/1951), after Mark Adler's puff -----------------------
  function inflate(src, outLen) {
    if (src.length < 6 || (src[0] & 15) !== 8 || ((src[0] << 8) | src[1]) % 31 !== 0 || (src[1] & 32))
      throw new Error("the page's data is not a zlib stream");
    var out = new Uint8Array(outLen), op = 0, pos = 2, bitbuf = 0, bitcnt = 0;
    function bits(n) {
      while (bitcnt < n) {
        if (pos >= src.length) throw new Error("the page's data is truncated");
        bitbuf |= src[pos++] << bitcnt;
        bitcnt += 8;
      }
      var v = bitbuf & ((1 << n) - 1);
      bitbuf >>>= n;
      bitcnt -= n;
      return v;
    }
    // Canonical Huffman code from code lengths: counts per length, symbols by code.
    function build(lengths, n) {
      var count = new Int16Array(16), offs = new Int16Array(16), symbol = new Int16Array(n);
      for (var s = 0; s < n; s++) count[lengths[s]]++;
      for (var l = 1; l < 15; l++) offs[l + 1] = offs[l] + count[l];
      for (s = 0; s < n; s++) if (lengths[s]) symbol[offs[lengths[s]]++] = s;
      return { count: count, symbol: symbol };
    }
    function decode(h) {
      var code = 0, first = 0, index = 0;
      for (var len = 1; len < 16; len++) {
        code |= bits(1);
        var c = h.count[len];
        if (code - c < first) return h.symbol[index + (code - first)];
        index += c; first += c; first <<= 1; code <<= 1;
      }
      throw new Error("the page's data has a bad Huffman code");
    }
    function codes(lencode, distcode) {
      for (;;) {
        var sym = decode(lencode);
        if (sym < 256) {
          if (op >= outLen) throw new Error("the page's data inflates too long");
          out[op++] = sym;
        } else if (sym === 256) {
          return;
        } else {
          sym -= 257;
          if (sym >= 29) throw new Error("the page's data has a bad length code");
          var len = LBASE[sym] + bits(LEXT[sym]);
          var ds = decode(distcode);
          if (ds >= 30) throw new Error("the page's data has a bad distance code");
          var dist = DBASE[ds] + bits(DEXT[ds]);
          if (dist > op || op + len > outLen) throw new Error("the page's data has a bad back-reference");
          for (var k = 0; k < len; k++, op++) out[op] = out[op - dist];
        }
      }
    }
    var fixedLen = null, fixedDist = null, last;
    do {
      last = bits(1);
      var type = bits(2);
      if (type === 0) {
        bitbuf = 0; bitcnt = 0; // stored: byte aligned
        if (pos + 4 > src.length) throw new Error("the page's data is truncated");
        var n = src[pos] | (src[pos + 1] << 8);
        if ((n ^ 0xffff) !== (src[pos + 2] | (src[pos + 3] << 8))) throw new Error("the page's data has a bad stored block");
        pos += 4;
        if (pos + n > src.length || op + n > outLen) throw new Error("the page's data is truncated");
        out.set(src.subarray(pos, pos + n), op);
        pos += n; op += n;
      } else if (type === 1) {
        if (!fixedLen) {
          var l = new Uint8Array(288), d = new Uint8Array(30);
          for (var i = 0; i < 288; i++) l[i] = i < 144 ? 8 : i < 256 ? 9 : i < 280 ? 7 : 8;
          for (i = 0; i < 30; i++) d[i] = 5;
          fixedLen = build(l, 288); fixedDist = build(d, 30);
        }
        codes(fixedLen, fixedDist);
      } else if (type === 2) {
        var nlen = bits(5) + 257, ndist = bits(5) + 1, ncode = bits(4) + 4;
        if (nlen > 286 || ndist > 30) throw new Error("the page's data has bad code counts");
        var cl = new Uint8Array(19);
        for (i = 0; i < ncode; i++) cl[ORDER[i]] = bits(3);
        var clcode = build(cl, 19), all = new Uint8Array(nlen + ndist), at = 0;
        while (at < nlen + ndist) {
          var sym = decode(clcode);
          if (sym < 16) { all[at++] = sym; continue; }
          var val = 0, rep;
          if (sym === 16) {
            if (at === 0) throw new Error("the page's data repeats no length");
            val = all[at - 1]; rep = 3 + bits(2);
          } else if (sym === 17) rep = 3 + bits(3);
          else rep = 11 + bits(7);
          if (at + rep > nlen + ndist) throw new Error("the page's data has too many lengths");
          while (rep--) all[at++] = val;
        }
        codes(build(all.subarray(0, nlen), nlen), build(all.subarray(nlen), ndist));
      } else {
        throw new Error("the page's data has a bad block type");
      }
    } while (!last);
    if (op !== outLen) throw new Error("the page's data inflated to " + op + " bytes, expected " + outLen);
    return out;
  }

  function b64(s) {
    var bin = atob(s);
    var out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out.buffer;
  }

  // --- 4x4 matrices, column-major ---------------------------------------
  function perspective(fovy, aspect, n, f) {
    var t = 1 / Math.tan(fovy / 2);
    return new Float32Array([t / aspect, 0, 0, 0, 0, t, 0, 0, 0, 0, (f + n) / (n - f), -1, 0, 0, 2 * f * n / (n - f), 0]);
  }
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function norm(a) { var l = Math.sqrt(dot(a, a)) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
  function lookAt(eye, c, up) {
    var z = norm(sub(eye, c)), x = norm(cross(up, z)), y = cross(z, x);
    return new Float32Array([x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0, -dot(x, eye), -dot(y, eye), -dot(z, eye), 1]);
  }
  function mul(a, b) {
    var o = new Float32Array(16);
    for (var c = 0; c < 4; c++)
      for (var r = 0; r < 4; r++) {
        var s = 0;
        for (var k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
        o[c * 4 + r] = s;
      }
    return o;
  }
  // Pose [x, y, z, qx, qy, qz, qw] (quaternion need not be unit) to a matrix.
  function poseMatrix(p, o, out) {
    var x = p[o + 3], y = p[o + 4], z = p[o + 5], w = p[o + 6];
    var l = Math.sqrt(x * x + y * y + z * z + w * w) || 1;
    x /= l; y /= l; z /= l; w /= l;
    out[0] = 1 - 2 * (y * y + z * z); out[1] = 2 * (x * y + z * w); out[2] = 2 * (x * z - y * w); out[3] = 0;
    out[4] = 2 * (x * y - z * w); out[5] = 1 - 2 * (x * x + z * z); out[6] = 2 * (y * z + x * w); out[7] = 0;
    out[8] = 2 * (x * z + y * w); out[9] = 2 * (y * z - x * w); out[10] = 1 - 2 * (x * x + y * y); out[11] = 0;
    out[12] = p[o]; out[13] = p[o + 1]; out[14] = p[o + 2]; out[15] = 1;
  }

  function main(D, buf) {
    // A section [offset, length] of the inflated data as a typed array.
    function view(Type, sec) { return new Type(buf, sec[0], sec[1] / Type.BYTES_PER_ELEMENT); }
    var canvas = document.getElementById("view");
    var q = new URLSearchParams(window.location.search);
    var opts = { antialias: true, depth: true, preserveDrawingBuffer: true };
    // ?webgl=1 forces WebGL 1 (to check the fallback path on a WebGL 2 browser).
    var gl = (q.get("webgl") === "1" ? null : canvas.getContext("webgl2", opts)) ||
      canvas.getContext("webgl", opts) || canvas.getContext("experimental-webgl", opts);
    if (!gl) throw new Error("this browser offers no WebGL context");
    var webgl2 = typeof WebGL2RenderingContext !== "undefined" && gl instanceof WebGL2RenderingContext;
    var uintExt = webgl2 || !!gl.getExtension("OES_element_index_uint");

    // --- shaders ---------------------------------------------------------
    // uBias moves a body towards the eye by a millimetre or two: adjacent
    // robot links share joint spheres of the same radius, tessellated in
    // different frames, which would otherwise z-fight into a speckle.
    var vs = "attribute vec3 aPos; attribute vec3 aNrm; uniform mat4 uModel; uniform mat4 uView; uniform mat4 uProj; uniform float uBias;" +
      "varying vec3 vN; varying vec3 vW;" +
      "void main() { vec4 w = uModel * vec4(aPos, 1.0); vW = w.xyz; vN = (uModel * vec4(aNrm, 0.0)).xyz;" +
      " vec4 e = uView * w; e.z += uBias; gl_Position = uProj * e; }";
    // Two-sided Lambert: a key light from above, a fill from the eye, ambient.
    var fs = "precision mediump float; uniform vec3 uColor; uniform vec3 uEye; varying vec3 vN; varying vec3 vW;" +
      "void main() { vec3 n = normalize(vN); vec3 v = normalize(uEye - vW); if (dot(n, v) < 0.0) n = -n;" +
      " float key = max(dot(n, normalize(vec3(0.35, 0.25, 1.0))), 0.0); float fill = max(dot(n, v), 0.0);" +
      " gl_FragColor = vec4(uColor * (0.28 + 0.5 * key + 0.3 * fill), 1.0); }";
    function shader(type, src) {
      var s = gl.createShader(type);
      gl.shaderSource(s, src);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error("shader: " + gl.getShaderInfoLog(s));
      return s;
    }
    var prog = gl.createProgram();
    gl.attachShader(prog, shader(gl.VERTEX_SHADER, vs));
    gl.attachShader(prog, shader(gl.FRAGMENT_SHADER, fs));
    gl.linkProgram(prog);
    if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error("program: " + gl.getProgramInfoLog(prog));
    gl.useProgram(prog);
    var aPos = gl.getAttribLocation(prog, "aPos"), aNrm = gl.getAttribLocation(prog, "aNrm");
    var uModel = gl.getUniformLocation(prog, "uModel"), uView = gl.getUniformLocation(prog, "uView");
    var uProj = gl.getUniformLocation(prog, "uProj"), uBias = gl.getUniformLocation(prog, "uBias");
    var uColor = gl.getUniformLocation(prog, "uColor"), uEye = gl.getUniformLocation(prog, "uEye");
    gl.enableVertexAttribArray(aPos);
    gl.enableVertexAttribArray(aNrm);

    // --- meshes ------------------------------------------------------------
    var nb = D.bodies.length;
    var meshes = D.bodies.map(function (b) {
      var pos = view(Float32Array, b.mesh.p), nrm = view(Int8Array, b.mesh.n);
      var idx = view(b.mesh.wide ? Uint32Array : Uint16Array, b.mesh.i);
      if (b.mesh.wide && !uintExt) throw new Error("body " + b.name + " needs 32-bit indices, which this WebGL lacks");
      var m = { count: idx.length, type: b.mesh.wide ? gl.UNSIGNED_INT : gl.UNSIGNED_SHORT };
      m.pos = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, m.pos); gl.bufferData(gl.ARRAY_BUFFER, pos, gl.STATIC_DRAW);
      m.nrm = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, m.nrm); gl.bufferData(gl.ARRAY_BUFFER, nrm, gl.STATIC_DRAW);
      m.idx = gl.createBuffer(); gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, m.idx); gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, idx, gl.STATIC_DRAW);
      return m;
    });

    // --- poses -------------------------------------------------------------
    var dyn = D.dynamic, nd = dyn.length;
    // Poses: i16 differences from the previous frame, low-byte plane then high-byte plane.
    var nv = D.frames * nd * 7, stride = nd * 7;
    if (D.framePoses[1] !== 2 * nv) throw new Error("pose table has " + D.framePoses[1] + " bytes, expected " + 2 * nv);
    var planes = view(Uint8Array, D.framePoses), frames = new Int16Array(nv);
    for (var v = 0; v < nv; v++) frames[v] = (v >= stride ? frames[v - stride] : 0) + (planes[v] | (planes[nv + v] << 8));
    var pose = new Float32Array(nb * 7);
    D.bodies.forEach(function (b, i) { if (b.pose) for (var k = 0; k < 7; k++) pose[i * 7 + k] = b.pose[k]; });
    function frameTime(k) { return Math.min(k / D.fps, D.duration); }
    function posesAt(t) {
      var f = Math.max(0, Math.min(D.frames - 1, Math.floor(t * D.fps)));
      var g = Math.min(f + 1, D.frames - 1);
      var t0 = frameTime(f), t1 = frameTime(g);
      var a = t1 > t0 ? Math.max(0, Math.min(1, (t - t0) / (t1 - t0))) : 0;
      for (var d = 0; d < nd; d++) {
        var o = (f * nd + d) * 7, p = (g * nd + d) * 7, out = dyn[d] * 7;
        for (var k = 0; k < 7; k++) {
          var s = k < 3 ? D.posScale : 1 / 32767;
          pose[out + k] = s * (frames[o + k] + a * (frames[p + k] - frames[o + k]));
        }
      }
    }
    function posesOfAttempt(at) {
      for (var d = 0; d < nd; d++) for (var k = 0; k < 7; k++) pose[dyn[d] * 7 + k] = at.poses[d][k];
    }

    // --- camera --------------------------------------------------------------
    function num(k, d) { var v = parseFloat(q.get(k)); return isFinite(v) ? v : d; }
    // Default: from above and behind the robot, both tables in sight.
    var cam = { yaw: num("yaw", D.view.yaw), pitch: num("pitch", D.view.pitch), dist: num("dist", D.view.distance), center: D.view.center };
    var home = { yaw: cam.yaw, pitch: cam.pitch, dist: cam.dist };

    // --- state and drawing ---------------------------------------------------
    var time = 0, playing = false, attempt = -1, red = {};
    var model = new Float32Array(16);
    var firstDraw = true;
    function draw() {
      var dpr = window.devicePixelRatio || 1;
      var w = Math.max(1, Math.round(canvas.clientWidth * dpr)), h = Math.max(1, Math.round(canvas.clientHeight * dpr));
      if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
      gl.viewport(0, 0, w, h);
      gl.clearColor(0.93, 0.95, 0.98, 1);
      gl.enable(gl.DEPTH_TEST);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      var cp = Math.cos(cam.pitch), c = cam.center;
      var eye = [c[0] + cam.dist * cp * Math.cos(cam.yaw), c[1] + cam.dist * cp * Math.sin(cam.yaw), c[2] + cam.dist * Math.sin(cam.pitch)];
      gl.uniformMatrix4fv(uView, false, lookAt(eye, c, [0, 0, 1]));
      gl.uniformMatrix4fv(uProj, false, perspective(0.7, w / h, 0.05, 60));
      gl.uniform3f(uEye, eye[0], eye[1], eye[2]);
      for (var i = 0; i < nb; i++) {
        var m = meshes[i];
        if (!m.count) continue;
        poseMatrix(pose, i * 7, model);
        gl.uniformMatrix4fv(uModel, false, model);
        var col = red[i] ? [0.92, 0.1, 0.1] : D.bodies[i].color;
        gl.uniform3f(uColor, col[0], col[1], col[2]);
        gl.uniform1f(uBias, D.bodies[i].bias || 0);
        gl.bindBuffer(gl.ARRAY_BUFFER, m.pos); gl.vertexAttribPointer(aPos, 3, gl.FLOAT, false, 0, 0);
        gl.bindBuffer(gl.ARRAY_BUFFER, m.nrm); gl.vertexAttribPointer(aNrm, 3, gl.BYTE, true, 0, 0);
        gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, m.idx);
        gl.drawElements(gl.TRIANGLES, m.count, m.type, 0);
      }
      if (firstDraw) {
        firstDraw = false;
        var err = gl.getError();
        if (err !== gl.NO_ERROR) throw new Error("WebGL error " + err + " while drawing");
        setStatus("ok", "ok (" + (webgl2 ? "WebGL 2" : "WebGL 1") + ", " + nb + " bodies)");
      }
    }
    var pending = false;
    function redraw() {
      if (pending) return;
      pending = true;
      requestAnimationFrame(function () { pending = false; draw(); });
    }

    // --- UI --------------------------------------------------------------------
    var slider = document.getElementById("slider"), timeEl = document.getElementById("time"), playBtn = document.getElementById("play");
    var stepsEl = document.getElementById("steps"), attemptsEl = document.getElementById("attempts");
    document.getElementById("info").textContent = "task " + D.problem.task + ", " + D.problem.objects + " objects, seed " + D.problem.seed +
      " | " + D.steps.length + " steps, " + D.duration.toFixed(1) + " s of plan time | drag: orbit, wheel: zoom, double-click: reset view, space: play";
    var stepItems = D.steps.map(function (s, k) {
      var li = document.createElement("li");
      li.innerHTML = "";
      var b = document.createElement("b"); b.textContent = s.op + " " + s.args; li.appendChild(b);
      var l = document.createElement("span"); l.className = "label"; l.textContent = " " + s.label; li.appendChild(l);
      var th = document.createElement("div"); th.className = "theta";
      th.textContent = "θ = [" + s.theta.map(function (x) { return x.toFixed(3); }).join(", ") + "]  t = " + s.t.toFixed(2) + " s";
      li.appendChild(th);
      li.addEventListener("click", function () { pause(); setTime(s.t); });
      stepsEl.appendChild(li);
      return li;
    });
    if (!D.steps.length) {
      var li = document.createElement("li"); li.textContent = "no plan: the initial state is shown"; stepsEl.appendChild(li);
    }
    var attemptItems = D.attempts.map(function (at, k) {
      var li = document.createElement("li");
      li.textContent = at.text;
      li.addEventListener("click", function () { showAttempt(k); });
      attemptsEl.appendChild(li);
      return li;
    });
    if (!D.attemptsGiven) {
      document.getElementById("attempts-title").style.display = "none";
    } else if (!D.attempts.length) {
      var li2 = document.createElement("li"); li2.textContent = "none (no failed attempt had an end-pose collision)"; attemptsEl.appendChild(li2);
    }

    function currentStep(t) {
      var j = -1;
      for (var k = 0; k < D.steps.length; k++) if (D.steps[k].t <= t + 1e-9) j = k;
      return j;
    }
    function setTime(t) {
      attempt = -1; red = {};
      attemptItems.forEach(function (li) { li.className = ""; });
      time = Math.max(0, Math.min(D.duration, t));
      posesAt(time);
      slider.value = D.duration > 0 ? Math.round(1000 * time / D.duration) : 0;
      var j = currentStep(time);
      stepItems.forEach(function (li, k) {
        var cur = k === j;
        if (cur && li.className !== "cur" && li.scrollIntoView) li.scrollIntoView({ block: "nearest" });
        li.className = cur ? "cur" : "";
      });
      timeEl.textContent = "t = " + time.toFixed(2) + " / " + D.duration.toFixed(2) + " s" + (j >= 0 ? ", step " + (j + 1) + "/" + D.steps.length : "");
      redraw();
    }
    function showAttempt(k) {
      pause();
      attempt = k; red = {};
      D.attempts[k].red.forEach(function (b) { red[b] = true; });
      posesOfAttempt(D.attempts[k]);
      attemptItems.forEach(function (li, i) { li.className = i === k ? "cur" : ""; });
      if (attemptItems[k].scrollIntoView) attemptItems[k].scrollIntoView({ block: "nearest" });
      stepItems.forEach(function (li) { li.className = ""; });
      timeEl.textContent = "failed attempt " + (k + 1) + " of " + D.attempts.length + " (colliding bodies in red)";
      redraw();
    }
    var last = 0;
    function tick(now) {
      if (!playing) return;
      var dt = last ? (now - last) / 1000 : 0;
      last = now;
      setTime(time + dt);
      if (time >= D.duration) { pause(); return; }
      requestAnimationFrame(tick);
    }
    function play() {
      if (attempt >= 0 || time >= D.duration) setTime(attempt >= 0 ? time : 0);
      playing = true; last = 0; playBtn.textContent = "Pause";
      requestAnimationFrame(tick);
    }
    function pause() { playing = false; playBtn.textContent = "Play"; }
    playBtn.addEventListener("click", function () { if (playing) pause(); else play(); });
    slider.addEventListener("input", function () { pause(); setTime(D.duration * slider.value / 1000); });
    window.addEventListener("keydown", function (e) {
      if (e.code === "Space" && e.target.tagName !== "INPUT") { e.preventDefault(); if (playing) pause(); else play(); }
    });

    var drag = null;
    canvas.addEventListener("pointerdown", function (e) { drag = { x: e.clientX, y: e.clientY }; canvas.setPointerCapture(e.pointerId); canvas.classList.add("dragging"); });
    canvas.addEventListener("pointermove", function (e) {
      if (!drag) return;
      cam.yaw -= 0.008 * (e.clientX - drag.x);
      cam.pitch = Math.max(-1.5, Math.min(1.5, cam.pitch + 0.008 * (e.clientY - drag.y)));
      drag = { x: e.clientX, y: e.clientY };
      redraw();
    });
    function endDrag() { drag = null; canvas.classList.remove("dragging"); }
    canvas.addEventListener("pointerup", endDrag);
    canvas.addEventListener("pointercancel", endDrag);
    canvas.addEventListener("wheel", function (e) {
      e.preventDefault();
      cam.dist = Math.max(0.2, Math.min(30, cam.dist * Math.exp(0.001 * e.deltaY)));
      redraw();
    }, { passive: false });
    canvas.addEventListener("dblclick", function () { cam.yaw = home.yaw; cam.pitch = home.pitch; cam.dist = home.dist; redraw(); });
    window.addEventListener("resize", redraw);

    // --- start ---------------------------------------------------------------
    var t0 = parseFloat(q.get("t"));
    var ak = parseInt(q.get("attempt"), 10);
    if (ak >= 1 && ak <= D.attempts.length) {
      setTime(0);
      showAttempt(ak - 1);
    } else if (isFinite(t0)) {
      setTime(t0);
    } else {
      setTime(0);
      if (D.duration > 0) play();
    }
    // Draw once now too, so that the status is known without waiting for a frame.
    draw();
  }
})();
