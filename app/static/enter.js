// The page to type a personal code on (/entrar): the link of the codes' CSV carries the code in the fragment
// (/entrar#XXXX-XXXX, which no server or log sees); put it in the box, then take it out of the address.
(function () {
  var h = decodeURIComponent(location.hash.slice(1));
  if (h) {
    document.getElementById('code-input').value = h;
    history.replaceState(null, '', location.pathname + location.search);
  }
})();
